// Cell-list neighbour pairs against all-pairs brute force; the DEM's results bit-identical for 1 and 2 OpenMP
// threads (a dense, frictional, damped pile of 150 hexapods with contacts, walls and neighbour rebuilds).
#include "ct/dem/neighbor.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <cstring>
#include <random>

#include "ct/dem/pour.hpp"
#include "ct/dem/system.hpp"

using namespace ct::dem;
using Eigen::Vector3d;

TEST(DemNeighbor, CellListMatchesBruteForce) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> U(0, 1);
  for (int trial = 0; trial < 3; ++trial) {
    const int n = 300;
    std::vector<Vector3d> x(n);
    std::vector<double> rb(n);
    for (int i = 0; i < n; ++i) {
      x[i] = Vector3d(U(rng), U(rng), 3 * U(rng)) * (trial == 2 ? 10.0 : 1.0);  // trial 2: sparse, large box
      rb[i] = 0.02 + 0.05 * U(rng);
    }
    const double skin = 0.01;
    const auto got = neighbor_pairs(x, rb, skin);
    std::vector<std::pair<std::int64_t, std::int64_t>> want;
    for (int i = 0; i < n; ++i)
      for (int j = i + 1; j < n; ++j)
        if ((x[i] - x[j]).norm() < rb[i] + rb[j] + skin) want.emplace_back(i, j);
    EXPECT_EQ(got, want) << "trial " << trial;
    if (trial < 2) EXPECT_GT(want.size(), 40u);
  }
  EXPECT_TRUE(neighbor_pairs({}, {}, 0.1).empty());
}

namespace {

System dense_pile() {
  PourOptions o;
  o.shape = ct::StarShape::hexapod(3.0, 10.0);
  o.time_step.modulus_softening = 1e-3;  // physics realism is not the point here: a larger step, a quick pile
  System sys = make_pour_system(o);
  std::mt19937_64 rng(9);
  std::normal_distribution<double> N(0, 1);
  // A jittered lattice at 10.2 mm spacing (no initial overlap: L = 10 mm); random velocities and gravity pile them.
  for (int i = 0; i < 150; ++i) {
    Body b;
    b.x_m = Vector3d(-0.02 + 0.0101 * (i % 5), -0.02 + 0.0101 * ((i / 5) % 5), 0.0052 + 0.0101 * (i / 25)) +
            1e-5 * Vector3d(N(rng), N(rng), N(rng));
    b.q = Eigen::Quaterniond(N(rng), N(rng), N(rng), N(rng)).normalized();
    b.v_m_s = 0.5 * Vector3d(N(rng), N(rng), N(rng));
    add_body(sys, b);
  }
  return sys;
}

}  // namespace

TEST(DemNeighbor, BitIdenticalForOneAndTwoThreads) {
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  System a = dense_pile();
  advance(a, 1000);
  std::printf("dt = %.3g s, %zu pairs, %lld neighbour builds, max overlap %.3g m\n", a.dt_s, a.pairs.size(),
              static_cast<long long>(a.stats.neighbor_builds), a.stats.max_overlap_m);
  omp_set_num_threads(2);
  System b = dense_pile();
  advance(b, 1000);
  omp_set_num_threads(saved);
  ASSERT_EQ(a.bodies.size(), b.bodies.size());
  EXPECT_GT(a.pairs.size(), 64u);  // the pair and particle loops did run in parallel (> 64 items)
  EXPECT_GT(a.stats.neighbor_builds, 1);
  for (size_t i = 0; i < a.bodies.size(); ++i) {
    EXPECT_EQ(std::memcmp(a.bodies[i].x_m.data(), b.bodies[i].x_m.data(), sizeof(double) * 3), 0) << i;
    EXPECT_EQ(std::memcmp(a.bodies[i].v_m_s.data(), b.bodies[i].v_m_s.data(), sizeof(double) * 3), 0) << i;
    EXPECT_EQ(std::memcmp(a.bodies[i].q.coeffs().data(), b.bodies[i].q.coeffs().data(), sizeof(double) * 4), 0) << i;
    EXPECT_EQ(std::memcmp(a.bodies[i].L_body.data(), b.bodies[i].L_body.data(), sizeof(double) * 3), 0) << i;
  }
  const auto ca = contacts(a), cb = contacts(b);
  ASSERT_EQ(ca.size(), cb.size());
  std::int64_t sliding_or_sticking = 0;
  for (size_t k = 0; k < ca.size(); ++k) {
    EXPECT_EQ(ca[k].i, cb[k].i);
    EXPECT_EQ(ca[k].j, cb[k].j);
    EXPECT_EQ(std::memcmp(ca[k].force_on_i_n.data(), cb[k].force_on_i_n.data(), sizeof(double) * 3), 0);
    if (ca[k].j >= 0) ++sliding_or_sticking;
  }
  EXPECT_GT(sliding_or_sticking, 10);  // a real pile: particle–particle contacts (20 here)
}
