// Cell-list neighbour pairs against all-pairs brute force; the DEM's results bit-identical for 1 and 2 OpenMP
// threads (a dense, frictional, damped pile of 150 hexapods with contacts, walls and neighbour rebuilds).
#include "ct/dem/neighbor.hpp"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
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

// The neighbour lists are exact (system.hpp): the skin only changes how often they are rebuilt and how many capsule
// pairs are checked, never a force — the same pile with skins of 0.3 mm and 4 mm is bit-identical.
TEST(DemNeighbor, BitIdenticalForAnySkin) {
  System a = dense_pile(), b = dense_pile();
  a.skin_m = 0.3e-3;
  b.skin_m = 4e-3;
  advance(a, 1000);
  advance(b, 1000);
  EXPECT_GT(a.stats.neighbor_builds, 3 * b.stats.neighbor_builds);
  ASSERT_EQ(a.bodies.size(), b.bodies.size());
  for (size_t i = 0; i < a.bodies.size(); ++i) {
    EXPECT_EQ(std::memcmp(a.bodies[i].x_m.data(), b.bodies[i].x_m.data(), sizeof(double) * 3), 0) << i;
    EXPECT_EQ(std::memcmp(a.bodies[i].L_body.data(), b.bodies[i].L_body.data(), sizeof(double) * 3), 0) << i;
  }
  EXPECT_EQ(contacts(a).size(), contacts(b).size());
}

namespace {

// The list invariants of system.hpp, and exactness against brute force at the current positions: every capsule
// pair of every particle pair that touches now is in the lists and marked touching (a stale or wrongly skipped
// capsule pair, or an index past a list's end, fails here). Returns the number of touching capsule pairs.
int check_lists_against_brute_force(const System& sys) {
  const std::int64_t n = static_cast<std::int64_t>(sys.bodies.size());
  const std::int64_t ncp = static_cast<std::int64_t>(sys.capsule_pairs.size());
  std::int64_t prev_end = 0;
  for (size_t k = 0; k < sys.pairs.size(); ++k) {
    const PairRecord& p = sys.pairs[k];
    EXPECT_TRUE(0 <= p.i && p.i < p.j && p.j < n) << k;
    if (k > 0) EXPECT_TRUE(sys.pairs[k - 1].i < p.i || (sys.pairs[k - 1].i == p.i && sys.pairs[k - 1].j < p.j)) << k;
    EXPECT_EQ(p.begin, prev_end) << k;
    EXPECT_LT(p.begin, p.end) << k;
    EXPECT_LE(p.end, ncp) << k;
    prev_end = p.end;
  }
  EXPECT_EQ(prev_end, ncp);
  EXPECT_EQ(sys.pairs_of_begin.size(), static_cast<size_t>(n + 1));
  EXPECT_EQ(sys.pair_codes.size(), 2 * sys.pairs.size());
  int touching = 0;
  for (std::int64_t i = 0; i < n; ++i)
    for (std::int64_t j = i + 1; j < n; ++j) {
      const double ri = sys.types[sys.bodies[i].type].capsules.radius_m;
      const double rj = sys.types[sys.bodies[j].type].capsules.radius_m;
      const auto& si = sys.segs_lab[i];
      const auto& sj = sys.segs_lab[j];
      auto it = std::lower_bound(sys.pairs.begin(), sys.pairs.end(), std::make_pair(i, j),
                                 [](const PairRecord& p, const std::pair<std::int64_t, std::int64_t>& key) {
                                   return p.i < key.first || (p.i == key.first && p.j < key.second);
                                 });
      const bool listed = it != sys.pairs.end() && it->i == i && it->j == j;
      for (int a = 0; a < static_cast<int>(si.size()); ++a)
        for (int b = 0; b < static_cast<int>(sj.size()); ++b) {
          if (!capsule_contact(si[a], ri, sj[b], rj).touching) continue;
          ++touching;
          if (!listed) {
            ADD_FAILURE() << "pair " << i << "-" << j << " touches but is not listed";
            return -1;
          }
          bool found = false;
          for (std::int64_t c = it->begin; c < it->end; ++c)
            if (sys.capsule_pairs[c].a == a && sys.capsule_pairs[c].b == b) found = sys.capsule_pairs[c].touching;
          EXPECT_TRUE(found) << "capsules " << i << ":" << a << " - " << j << ":" << b << " touch, not in the list";
        }
    }
  return touching;
}

}  // namespace

// Regression: the rework's pair/spring lists on data-synthetic/regenerate.sh's first pour (30 α = 3.3 hexapods, a
// 30 mm tube, softening 0.01, seed 3) — reported to crash advance() in Release. Poured 0.8 s (the releases so far,
// the first ones landed), then stepped on in chunks with the lists checked against brute force after each
// (rebuilds, contacts made and lost between the checks).
TEST(DemNeighbor, ListsExactOnTheDataSyntheticPour) {
  PourOptions o;
  o.shape = ct::StarShape::hexapod(3.0, 9.9);
  o.n_target = 30;
  o.n_per_release = 5;
  o.tube_radius_m = 0.015;
  o.time_step.modulus_softening = 0.01;
  o.max_time_s = 0.8;
  o.seed = 3;
  System sys;
  const PourResult r = pour(o, &sys);
  ASSERT_FALSE(r.nan_found);
  int max_touching = 0;
  const std::int64_t builds0 = sys.stats.neighbor_builds;
  for (int chunk = 0; chunk < 40; ++chunk) {
    advance(sys, 500);
    max_touching = std::max(max_touching, check_lists_against_brute_force(sys));
    if (HasFailure()) return;
  }
  std::printf("%zu bodies, %lld neighbour builds in 2e4 steps, up to %d touching capsule pairs\n", sys.bodies.size(),
              static_cast<long long>(sys.stats.neighbor_builds - builds0), max_touching);
  EXPECT_GT(max_touching, 10);                      // a pile with contacts, not free fall
  EXPECT_GT(sys.stats.neighbor_builds - builds0, 5);  // the lists were rebuilt in between
}
