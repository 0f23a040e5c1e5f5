// The pour protocol on extreme shapes (α = 1.2: 16 in a 10 mm tube; α = 20: 12 in the paper's 96 mm tube; the real
// modulus, the paper's release height): no NaN, none lost or escaped, every particle inserted, overlaps below 5 % of
// d, a pile (at least half of the particles touching another particle at the end, so they did meet), and
// (α = 20) settled by the protocol's kinetic-energy criterion with every particle touching something. The DEM → scene
// edge round-trips through write_scene / read_scene.
#include "ct/dem/pour.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "support/testutil.hpp"

using namespace ct::dem;

namespace {

// require_settled: nearly spherical particles (α = 1.2) roll on the floor for seconds (no rolling resistance in
// the model, as in LAMMPS's gran/hertz/history), so only the safety checks are asserted there, over max_time_s.
void run_extreme(double L_mm, int n, int per_release, double tube_radius_m, double max_time_s,
                 bool require_settled) {
  PourOptions o;
  o.tube_radius_m = tube_radius_m;
  o.shape = ct::StarShape::hexapod(3.0, L_mm);
  o.n_target = n;
  o.n_per_release = per_release;
  o.max_time_s = max_time_s;
  o.seed = 3;
  System sys;
  const PourResult r = pour(o, &sys);
  std::printf("alpha=%.1f: n=%d, t=%.3f s, %lld steps, dt=%.3g s (%.3f T_R, %.4f t_c, %s), KE/particle=%.3g J "
              "(threshold %.3g), max overlap %.4f d, settled %d, cpu %.2f s\n",
              L_mm / 3.0, r.n_inserted, r.time_s, static_cast<long long>(r.steps), r.time_step.dt_s,
              r.time_step.fraction_of_rayleigh, r.time_step.fraction_of_collision, r.time_step.limited_by.c_str(),
              r.ke_per_particle_j, r.settle_ke_j, r.max_overlap_m / 3e-3, r.settled, r.cpu_time_s);
  EXPECT_FALSE(r.nan_found);
  EXPECT_EQ(r.n_inserted, n);
  EXPECT_EQ(r.n_escaped, 0);
  if (require_settled) EXPECT_TRUE(r.settled);
  EXPECT_GT(r.time_s, 0.25);  // past the fall (0.19 s from 18 cm)
  EXPECT_LT(r.max_overlap_m, 0.05 * 3e-3);
  EXPECT_GT(r.max_overlap_m, 0.0);  // they did land
  ASSERT_EQ(sys.bodies.size(), static_cast<size_t>(n));
  const double rb = L_mm * 0.5e-3;
  for (const Body& b : sys.bodies) {
    EXPECT_LT(b.x_m.head<2>().norm(), tube_radius_m);  // inside the tube
    EXPECT_GT(b.x_m.z(), 0.0);
    EXPECT_LT(b.x_m.z(), 0.18 - rb);           // fallen
  }
  // A pile, not particles side by side on the floor: at least half of the particles touch another particle.
  const auto cs = contacts(sys);
  std::vector<int> touches_particle(n, 0);
  for (const auto& c : cs)
    if (c.j >= 0) touches_particle[c.i] = touches_particle[c.j] = 1;
  int pp = 0;
  for (int v : touches_particle) pp += v;
  std::printf("  %d of %d particles touch another particle (%zu contacts)\n", pp, n, cs.size());
  EXPECT_GE(pp, n / 2);
  // A settled pile: every particle touches something (floor, wall or another particle). Asserted where settling is
  // (require_settled, which asserted r.settled above); α = 1.2 rolls on for seconds (see above): its pile is not one.
  if (!require_settled) return;
  std::vector<int> touched(n, 0);
  for (const auto& c : cs) {
    touched[c.i] = 1;
    if (c.j >= 0) touched[c.j] = 1;
  }
  for (int i = 0; i < n; ++i) EXPECT_EQ(touched[i], 1) << "particle " << i << " floats";
}

}  // namespace

TEST(DemPour, ExtremeShapeAlpha1p2) { run_extreme(3.6, 16, 8, 0.005, 0.6, false); }

TEST(DemPour, ExtremeShapeAlpha20) { run_extreme(60.0, 12, 3, 0.048, 2.0, true); }

TEST(DemPour, SceneRoundTripAndOptions) {
  PourOptions o;
  o.shape = ct::StarShape::hexapod(3.0, 10.0);
  o.n_target = 3;
  o.n_per_release = 3;
  o.release_height_m = 0.02;
  o.max_time_s = 0.05;  // not settled: a snapshot is enough here
  System sys;
  const PourResult r = pour(o, &sys);
  EXPECT_FALSE(r.settled);
  EXPECT_NEAR(r.time_s, 0.05, 2 * r.time_step.dt_s + o.check_interval_s);
  const auto cs = contacts(sys);
  const ct::synth::Scene sc = to_scene(sys, 0.1, cs);
  ct::test::TempDir tmp;
  ct::synth::write_scene(tmp / "pour.json", sc);
  const ct::synth::Scene back = ct::synth::read_scene(tmp / "pour.json");
  ASSERT_EQ(back.particles.size(), 3u);
  const auto ps = poses(sys);
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR((back.particles[i].centre_mm - ps[i].centre_mm).norm(), 0.0, 1e-9);
    EXPECT_NEAR((back.particles[i].R - ps[i].R).norm(), 0.0, 1e-9);
  }
  ASSERT_EQ(back.tubes.size(), 1u);
  EXPECT_NEAR(back.tubes[0].inner_radius_mm, 48.0, 1e-12);
  ASSERT_TRUE(back.floor.has_value());
  EXPECT_EQ(back.contacts.size(), cs.size());
  // Scene convention: normal from a to b, force on b by a — the negatives of the DEM record's.
  for (size_t k = 0; k < cs.size(); ++k) {
    EXPECT_NEAR((back.contacts[k].normal + cs[k].normal).norm(), 0.0, 1e-9);
    EXPECT_NEAR((back.contacts[k].force_n + cs[k].force_on_i_n).norm(), 0.0, 1e-9 + 1e-9 * cs[k].force_on_i_n.norm());
  }
  // Bad options are parameter errors.
  PourOptions bad = o;
  bad.n_target = 0;
  EXPECT_THROW(pour(bad), ct::ParameterError);
  bad = o;
  bad.shape = ct::StarShape::hexapod(3.0, 100.0);  // L/2 = 50 mm > tube radius
  EXPECT_THROW(pour(bad), ct::ParameterError);
}

TEST(DemPour, PackingFractionDefinitions) {
  // Spheres (d = 9.5 mm) on a simple cubic lattice of spacing 10 mm inside the tube, 6 layers from z = 4.75 mm.
  PourOptions o;
  o.shape = ct::StarShape::sphere(9.5);
  o.material = Material::acrylic();
  System sys = make_pour_system(o);
  const double r = 4.75e-3, R = 0.048;
  for (int k = 0; k < 6; ++k)
    for (int j = -4; j <= 4; ++j)
      for (int i = -4; i <= 4; ++i) {
        Body b;
        b.x_m = Eigen::Vector3d(0.01 * i, 0.01 * j, r + 0.01 * k);
        if (b.x_m.head<2>().norm() > R - r) continue;
        add_body(sys, b);
      }
  const auto pf = packing_fraction(sys, R, 40000);
  const double H = r + 0.05 + r;
  EXPECT_NEAR(pf.height_m, H, 1e-12);
  const double V = 4.0 / 3.0 * M_PI * r * r * r;
  EXPECT_NEAR(pf.to_top, sys.bodies.size() * V / (M_PI * R * R * H), 1e-9);
  // Independent estimate of the bulk fraction: pseudo-random points in the slab [H/4, 3H/4], inside test |p − c| < r.
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> U(0, 1);
  std::int64_t in = 0, n = 40000;
  for (std::int64_t s = 0; s < n; ++s) {
    const double rr = R * std::sqrt(U(rng)), th = 2 * M_PI * U(rng);
    const Eigen::Vector3d p(rr * std::cos(th), rr * std::sin(th), 0.25 * H + 0.5 * H * U(rng));
    for (const Body& b : sys.bodies)
      if ((p - b.x_m).norm() < r) {
        ++in;
        break;
      }
  }
  const double ref = static_cast<double>(in) / n;
  EXPECT_NEAR(pf.bulk, ref, 4 * std::sqrt(ref * (1 - ref) / n) + 0.002);
  EXPECT_GT(pf.bulk, 0.3);
}
