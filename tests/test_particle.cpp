// Tests of the star-particle model: factories, exact union volume, inertia, signed distance.
// References: closed-form inclusion–exclusion (L ≥ 2d), the sphere formulas (α = 1), an independent 2-D chord
// integration written here (every line parallel to x meets each capsule of a centred star with axis-aligned arms in
// one interval centred at x = 0, so the union's chord is 2·max of the half-chords), and Monte Carlo.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <cstdio>
#include <random>

#include "ct/error.hpp"
#include "ct/particle.hpp"

namespace {

constexpr double kPi = std::numbers::pi;

// Half-chord along x at (y, z) of the capsule of radius r on the segment [−h, h] of axis `ax` (0 = x, 1 = y, 2 = z).
double half_chord(int ax, double y, double z, double r, double h) {
  if (ax == 0) {
    double q = r * r - y * y - z * z;
    return q < 0 ? -1 : h + std::sqrt(q);
  }
  double along = ax == 1 ? y : z, other = ax == 1 ? z : y;
  double e = std::max(0.0, std::abs(along) - h);
  double q = r * r - other * other - e * e;
  return q < 0 ? -1 : std::sqrt(q);
}

// ∫∫ over (y, z) of the chord length (and of ∫ |p|² along the chord), composite midpoint rule on the quadrant
// y, z ≥ 0 (four-fold symmetry). Outside [0, r] × [0, R] ∪ [0, R] × [0, r] (R = h + r) no capsule is met, so
// the two strips are integrated with cells of r/n across and about the same along. `axes` chooses the capsules.
std::pair<double, double> chord_integrals(double r, double h, std::vector<int> axes, int n) {
  const double R = h + r;
  double v = 0, m2 = 0;
  auto rect = [&](double y0, double y1, double z0, double z1) {
    const int ny = std::max(1, int(std::ceil(n * (y1 - y0) / r))), nz = std::max(1, int(std::ceil(n * (z1 - z0) / r)));
    const double dy = (y1 - y0) / ny, dz = (z1 - z0) / nz;
    for (int iy = 0; iy < ny; ++iy) {
      const double y = y0 + (iy + 0.5) * dy;
      for (int iz = 0; iz < nz; ++iz) {
        const double z = z0 + (iz + 0.5) * dz;
        double l = -1;
        for (int a : axes) l = std::max(l, half_chord(a, y, z, r, h));
        if (l <= 0) continue;
        v += 2 * l * dy * dz;
        m2 += 2 * (l * l * l / 3 + l * (y * y + z * z)) * dy * dz;
      }
    }
  };
  rect(0, R, 0, r);  // strip along y
  rect(0, r, r, R);  // strip along z above it
  return {4 * v, 4 * m2};
}

TEST(Particle, Factories) {
  auto h = ct::StarShape::hexapod(3, 30);
  ASSERT_EQ(h.n_arms(), 6);
  EXPECT_EQ(h.arms[0], Eigen::Vector3d(1, 0, 0));
  EXPECT_EQ(h.arms[1], Eigen::Vector3d(-1, 0, 0));
  EXPECT_EQ(h.arms[3], Eigen::Vector3d(0, -1, 0));
  EXPECT_EQ(h.arms[4], Eigen::Vector3d(0, 0, 1));
  EXPECT_DOUBLE_EQ(h.arm_half_length_mm(), 13.5);
  EXPECT_DOUBLE_EQ(h.aspect_ratio(), 10);
  auto s = ct::StarShape::sphere(9.5);
  EXPECT_TRUE(s.is_sphere());
  EXPECT_DOUBLE_EQ(s.L_mm, 9.5);
  EXPECT_THROW(ct::StarShape::hexapod(3, 2), ct::ParameterError);
  EXPECT_THROW(ct::StarShape::hexapod(0, 2), ct::ParameterError);
  EXPECT_THROW(ct::StarShape::hexapod(-1, 2), ct::ParameterError);
  EXPECT_THROW(ct::StarShape::sphere(0), ct::ParameterError);
  EXPECT_THROW(ct::StarShape::hexapod(NAN, 2), ct::ParameterError);
  EXPECT_DOUBLE_EQ(ct::bounding_radius_mm(h), 15);
  EXPECT_DOUBLE_EQ(ct::bounding_radius_mm(s), 4.75);
}

TEST(Particle, SphereVolumeAndInertiaExact) {
  auto s = ct::StarShape::sphere(2.0);
  EXPECT_NEAR(ct::volume_mm3(s), 4.0 / 3.0 * kPi, 1e-14);
  auto I = ct::inertia_unit_density_mm5(s);
  EXPECT_NEAR(I(0, 0), 8.0 / 15.0 * kPi, 1e-14);
  EXPECT_NEAR(I(0, 1), 0, 0);
  // density 1000 kg/m³, d = 2 mm: m = 4/3 π 1e-9 kg
  EXPECT_NEAR(ct::mass_kg(s, 1000), 4.0 / 3.0 * kPi * 1e-6, 1e-18);
}

TEST(Particle, HexapodAlphaOneIsTheSphere) {
  // α = 1: h = 0, every capsule is the ball. The quadrature must reproduce the ball exactly.
  const double d = 3.0, r = 1.5;
  EXPECT_NEAR(ct::hexapod_volume_quadrature_mm3(d, d) / (4.0 / 3.0 * kPi * r * r * r), 1.0, 1e-12);
  auto I = ct::inertia_unit_density_mm5(ct::StarShape::hexapod(d, d));
  EXPECT_NEAR(I(1, 1) / (8.0 / 15.0 * kPi * std::pow(r, 5)), 1.0, 1e-12);
  // and continuity just above α = 1
  double v1 = ct::volume_mm3(ct::StarShape::hexapod(d, d * (1 + 1e-9)));
  EXPECT_NEAR(v1 / (4.0 / 3.0 * kPi * r * r * r), 1.0, 1e-8);
}

TEST(Particle, QuadratureMatchesInclusionExclusion) {
  for (double alpha : {2.0, 2.5, 3.3, 6.7, 10.0, 20.0}) {
    const double d = 3.0, L = alpha * d;
    const double ie = ct::hexapod_volume_inclusion_exclusion_mm3(d, L);
    const double q = ct::hexapod_volume_quadrature_mm3(d, L);
    EXPECT_NEAR(q / ie, 1.0, 1e-12) << "alpha " << alpha;
  }
  // the closed form with numbers: d = 2 (r = 1), L = 6 (h = 2): 3(4π·2... ) spelled out
  const double r = 1, h = 2;
  const double expect = 3 * (kPi * r * r * 2 * h + 4.0 / 3.0 * kPi) - 16 + (16 - 8 * std::sqrt(2.0));
  EXPECT_NEAR(ct::volume_mm3(ct::StarShape::hexapod(2, 6)), expect, 1e-12);
  EXPECT_THROW(ct::hexapod_volume_inclusion_exclusion_mm3(3, 5), ct::ParameterError);
}

// 1 < α < 2 (caps overlapping other arms) and a few α ≥ 2: against the chord integration, with a tolerance taken
// from its own convergence: the midpoint rule on this integrand (square-root edges at the circles) converges as
// n^-1.5, so the error of the 4n result is about |I(n) − I(4n)| / 7; the tolerance is the full difference.
TEST(Particle, VolumeAndInertiaAgainstChordIntegration) {
  for (double alpha : {1.05, 1.3, 1.6, 1.9, 2.0, 3.3, 10.0}) {
    const double d = 2.0, r = 1.0, L = alpha * d, h = 0.5 * (L - d);
    auto s = ct::StarShape::hexapod(d, L);
    auto a = chord_integrals(r, h, {0, 1, 2}, 250);
    auto b = chord_integrals(r, h, {0, 1, 2}, 1000);
    const double V = ct::volume_mm3(s);
    const double tolV = std::max(std::abs(a.first - b.first), 1e-9 * V);
    EXPECT_LT(tolV, 1e-4 * V) << "reference not converged, alpha " << alpha;
    EXPECT_NEAR(V, b.first, tolV) << "alpha " << alpha;
    std::printf("alpha %.2f  V %.12g  chord(n) %.12g chord(4n) %.12g  rel.diff %.2e\n", alpha, V, a.first, b.first,
                (V - b.first) / V);
    auto I = ct::inertia_unit_density_mm5(s);
    const double I_ref = 2.0 / 3.0 * b.second;  // cubic symmetry: I = (2/3) ∫|p|² · Id
    const double tolI = std::max(2.0 / 3.0 * std::abs(a.second - b.second), 1e-9 * I_ref);
    EXPECT_LT(tolI, 1e-4 * I_ref);
    EXPECT_NEAR(I(0, 0), I_ref, tolI) << "alpha " << alpha;
    EXPECT_NEAR(I(2, 2), I_ref, tolI);
    EXPECT_EQ(I(0, 1), 0.0);
    // the union is strictly smaller than the summed parts (overlap counted once)
    const double parts = 3 * (kPi * r * r * 2 * h + 4.0 / 3.0 * kPi * r * r * r);
    if (alpha > 1.05) EXPECT_LT(V, parts - 1e-3);
  }
}

// Monte Carlo over the bounding cube, using signed_distance_mm only: checks the volume and the SDF agree.
TEST(Particle, SignedDistanceMonteCarloVolume) {
  std::mt19937_64 rng(7);
  for (double alpha : {1.4, 3.3}) {
    const double d = 2.0, L = alpha * d, R = 0.5 * L;
    auto s = ct::StarShape::hexapod(d, L);
    std::uniform_real_distribution<double> u(-R, R);
    const int n = 400000;
    int in = 0;
    for (int i = 0; i < n; ++i) in += ct::signed_distance_mm(s, {u(rng), u(rng), u(rng)}) < 0;
    const double p = double(in) / n, box = 8 * R * R * R;
    const double sigma = std::sqrt(p * (1 - p) / n) * box;
    EXPECT_NEAR(p * box, ct::volume_mm3(s), 4 * sigma) << "alpha " << alpha;
  }
}

TEST(Particle, SignedDistanceValues) {
  auto s = ct::StarShape::hexapod(2, 10);  // r = 1, h = 4
  EXPECT_DOUBLE_EQ(ct::signed_distance_mm(s, {0, 0, 0}), -1);
  EXPECT_DOUBLE_EQ(ct::signed_distance_mm(s, {5, 0, 0}), 0);        // tip
  EXPECT_DOUBLE_EQ(ct::signed_distance_mm(s, {0, -7, 0}), 2);       // beyond the −y tip
  EXPECT_DOUBLE_EQ(ct::signed_distance_mm(s, {2, 3, 0}), 1);        // beside the x arm at distance... min(3, 2) − 1
  EXPECT_NEAR(ct::signed_distance_mm(s, {3, 3, 0}), 3 - 1, 1e-15);  // equidistant from the x and y arms
  EXPECT_NEAR(ct::signed_distance_mm(s, {4, 0, 0.5}), -0.5, 1e-15);
  auto sp = ct::StarShape::sphere(4);
  EXPECT_DOUBLE_EQ(ct::signed_distance_mm(sp, {0, 3, 4}), 3);
}

// General arm sets (here a planar cross ±x, ±y) use the sphere-grid integration: checked at 1e-4 against the chord
// integration (the cross has axis-aligned arms, so the chord argument holds with the z capsule dropped).
TEST(Particle, GeneralArmSetCross) {
  ct::StarShape s;
  s.d_mm = 2;
  s.L_mm = 8;
  s.arms = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}};
  auto ref = chord_integrals(1.0, 3.0, {0, 1}, 600);
  EXPECT_NEAR(ct::volume_mm3(s) / ref.first, 1.0, 1e-4);
  auto I = ct::inertia_unit_density_mm5(s);
  EXPECT_GT(I(2, 2), I(0, 0));  // planar cross: the out-of-plane moment is the largest
  EXPECT_NEAR(I(0, 0), I(1, 1), 1e-6 * I(0, 0));
  EXPECT_NEAR((I(0, 0) + I(1, 1) + I(2, 2)) / (2 * ref.second), 1.0, 1e-4);  // trace = 2 ∫|p|²
}

}  // namespace
