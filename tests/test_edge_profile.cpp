// The scan's edge width (ct/edge_profile.hpp): the pooled fit on exact erf profiles (σ_e, and its σ against the
// spread over noise seeds), on particles rendered alone by the synth renderer at known PSF σ (spheres and hexapods
// α = 3.3 and 10, the edge width read off at the true poses), and `ct analyze`'s report on the data-synthetic pour
// (rendered at σ = 1) and on a render at σ = 1.8 that the fits are not told of.
#include "ct/edge_profile.hpp"

#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <random>

#include "ct/particle.hpp"
#include "ct/synth/render.hpp"
#include "support/testutil.hpp"

using namespace ct;

namespace {

double erf_cdf(double z) { return 0.5 * std::erfc(-z / std::sqrt(2.0)); }

// n_particles of exact profiles b + Δ Φ(−(s − δ)/σ_e) with their own levels and offsets, s uniform in [−3, 4.5],
// Gaussian noise σ_n = noise · Δ.
std::vector<EdgeSamples> exact_profiles(int n_particles, int n_samples, double sigma_e, double noise,
                                        std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> us(-3.0, 4.5), ub(4000, 8000), ud(15000, 25000), ush(-0.3, 0.3);
  std::normal_distribution<double> un(0, 1);
  std::vector<EdgeSamples> out(n_particles);
  for (std::size_t i = 0; i < out.size(); ++i) {
    EdgeSamples& e = out[i];
    e.particle = std::int64_t(i);
    const double b = ub(rng), d = ud(rng), shift = ush(rng);
    for (int q = 0; q < n_samples; ++q) {
      const double s = us(rng);
      e.s_vox.push_back(float(s));
      e.grey.push_back(float(b + d * erf_cdf(-(s - shift) / sigma_e) + noise * d * un(rng)));
    }
  }
  return out;
}

}  // namespace

TEST(EdgeProfile, PsfFromEdgeInvertsEdgeSigma) {
  for (double s : {0.0, 0.5, 1.0, 2.5}) EXPECT_NEAR(psf_sigma_from_edge(std::sqrt(s * s + 1.0 / 12.0)), s, 1e-12);
  EXPECT_EQ(psf_sigma_from_edge(0.1), 0.0);  // narrower than the unit voxel's own width
}

TEST(EdgeProfile, ExactProfilesAndTheSpreadOverSeeds) {
  // noise-free: σ_e to 1e-4 from a start 40 % off
  EdgeWidthOptions o;
  o.start_edge_sigma_vox = 1.0;
  const EdgeWidthFit clean = fit_edge_width(exact_profiles(10, 400, 1.4, 0.0, 1), o);
  ASSERT_TRUE(clean.measured());
  EXPECT_TRUE(clean.converged);
  EXPECT_NEAR(clean.edge_sigma_vox, 1.4, 1e-4);
  EXPECT_EQ(clean.particles, 10u);
  EXPECT_EQ(clean.samples, 4000u);
  // 5 % noise: unbiased within its σ, and the reported σ within 30 % of the spread over 24 seeds
  std::vector<double> est, sds;
  for (std::uint64_t seed = 0; seed < 24; ++seed) {
    const EdgeWidthFit f = fit_edge_width(exact_profiles(10, 400, 1.4, 0.05, 100 + seed), o);
    ASSERT_TRUE(f.measured());
    est.push_back(f.edge_sigma_vox);
    sds.push_back(f.edge_sigma_sd_vox);
  }
  double mean = 0, var = 0, sd_mean = 0;
  for (double e : est) mean += e / double(est.size());
  for (double e : est) var += (e - mean) * (e - mean) / double(est.size() - 1);
  for (double s : sds) sd_mean += s / double(sds.size());
  const double spread = std::sqrt(var);
  std::printf("σ_e 1.4: mean %.4f, spread %.4f, reported σ %.4f\n", mean, spread, sd_mean);
  EXPECT_NEAR(mean, 1.4, 3 * spread / std::sqrt(double(est.size())) + 1e-3);
  EXPECT_GT(sd_mean, 0.7 * spread);
  EXPECT_LT(sd_mean, 1.3 * spread);
}

TEST(EdgeProfile, NotMeasuredWithoutSamplesOrContrast) {
  EXPECT_FALSE(fit_edge_width({}).measured());
  std::vector<EdgeSamples> few = exact_profiles(3, 20, 1.0, 0.01, 2);  // under min_samples (50) each
  EXPECT_FALSE(fit_edge_width(few).measured());
  EdgeSamples flat;  // no contrast: the levels leave Δ ≤ 0
  for (int q = 0; q < 200; ++q) flat.s_vox.push_back(float(-3 + 0.04 * q)), flat.grey.push_back(5000.0f);
  EXPECT_FALSE(fit_edge_width(std::vector<EdgeSamples>{flat}).measured());
  EdgeWidthOptions bad;
  bad.min_samples = 2;
  EXPECT_THROW(fit_edge_width({}, bad), ParameterError);
  EdgeSampleOptions bs;
  bs.band_vox = 0;
  ContactBody b;
  b.radius_vox = 1;
  b.arms = {ArmSegment{}};
  Volume<std::uint16_t> v(Shape{4, 4, 4});
  EXPECT_THROW(edge_samples(v.view(), Offset{}, MaskView{}, b, {}, bs), ParameterError);
}

// Particles rendered alone at a known PSF σ, each at a random rotation and sub-voxel offset, 2 % noise: the edge width
// read off at the true poses gives the PSF σ within 2 % at d ≥ 10 and 3 % at d = 8 (the exact blurred ball on caps
// and spheres; what is left — measured 0.2–0.8 % low at d = 10–12, 1.6–2.7 % low at d = 8 — is the voxel box's
// non-Gaussian shape on a small ball and the sampled Gaussian kernel).
TEST(EdgeProfile, RenderedParticlesGiveTheirBlur) {
  struct Case {
    const char* name;
    double d_vox, L_vox;
  };
  const Case cases[] = {{"sphere d 12", 12, 12}, {"hexapod α 3.3 d 10", 10, 33}, {"hexapod α 10 d 8", 8, 80}};
  for (const Case& c : cases)
    for (double blur : {0.7, 1.0, 1.5, 2.0}) {
      const StarShape shape = c.L_vox > c.d_vox ? StarShape::hexapod(c.d_vox, c.L_vox) : StarShape::sphere(c.d_vox);
      std::mt19937_64 rng(7);
      std::uniform_real_distribution<double> u(-0.5, 0.5);
      std::vector<EdgeSamples> samples;
      for (int k = 0; k < 4; ++k) {
        synth::RenderParams rp;
        rp.background_level = 6000;
        rp.particle_level = 26000;
        rp.blur_sigma_vox = blur;
        rp.noise_sigma = 0.02 * 20000;
        rp.seed = 11 + k;
        const Eigen::Matrix3d R = test::random_rotation(rng);
        const synth::Alone a = synth::render_alone(shape, R, {}, 1.0, Eigen::Vector3d(u(rng), u(rng), u(rng)), rp);
        Pose pose;
        pose.centre_vox = a.centre_vox;
        pose.R = R;
        const ContactBody body = body_from_pose(k, pose, shape, 1.0);
        EdgeSampleOptions eo;
        eo.edge_sigma_vox = 1.04;  // the fits' default: the margins do not know the blur either
        std::size_t n = 0;
        for (EdgeSamples& g : edge_samples(a.grey.view(), Offset{}, MaskView{}, body, {}, eo)) {
          n += g.s_vox.size();
          samples.push_back(std::move(g));
        }
        EXPECT_GT(n, 300u) << c.name;
      }
      const EdgeWidthFit f = fit_edge_width(samples);
      ASSERT_TRUE(f.measured()) << c.name << " σ " << blur;
      std::printf("%-20s PSF σ %.1f: measured %.4f ± %.4f (σ_e %.4f, shift %.3f, %zu samples)\n", c.name, blur,
                  f.psf_sigma_vox, f.edge_sigma_sd_vox, f.edge_sigma_vox, f.median_shift_vox, f.samples);
      EXPECT_NEAR(f.psf_sigma_vox, blur, (c.d_vox >= 10 ? 0.02 : 0.03) * blur) << c.name;
      EXPECT_EQ(f.particles, 4u);
    }
}

// Six caps of samples, each in the band; a neighbour touching a cap removes those near it (and only those); the
// thinning keeps about max_samples.
TEST(EdgeProfile, SamplesKeepClearOfOtherSurfaces) {
  const StarShape shape = StarShape::hexapod(10, 50);
  synth::RenderParams rp;
  rp.background_level = 6000;
  rp.particle_level = 26000;
  rp.blur_sigma_vox = 1.0;
  const synth::Alone a = synth::render_alone(shape, Eigen::Matrix3d::Identity(), {}, 1.0, Eigen::Vector3d::Zero(), rp);
  Pose pose;
  pose.centre_vox = a.centre_vox;
  const ContactBody body = body_from_pose(0, pose, shape, 1.0);
  EdgeSampleOptions eo;
  eo.max_samples = 1000000;  // every voxel
  const auto count = [](const std::vector<EdgeSamples>& g) {
    std::size_t n = 0;
    for (const EdgeSamples& e : g) n += e.s_vox.size();
    return n;
  };
  const std::vector<EdgeSamples> alone = edge_samples(a.grey.view(), Offset{}, MaskView{}, body, {}, eo);
  ASSERT_EQ(alone.size(), 6u);  // the six caps
  for (const EdgeSamples& g : alone) {
    EXPECT_EQ(g.ball_radius_vox, 5.0);
    EXPECT_GT(g.s_vox.size(), 100u);
  }
  // a sphere of radius 5 touching the +x cap's side (the cap's centre 20 voxels from the particle's)
  ContactBody nb;
  nb.id = 1;
  nb.radius_vox = 5;
  nb.centre_vox = a.centre_vox + Eigen::Vector3d(20, 10, 0);
  nb.arms = {ArmSegment{nb.centre_vox, nb.centre_vox}};
  const ContactBody nbs[] = {nb};
  const std::vector<EdgeSamples> with = edge_samples(a.grey.view(), Offset{}, MaskView{}, body, nbs, eo);
  std::printf("samples: %zu alone (%zu on one cap), %zu with the neighbour\n", count(alone), alone[0].s_vox.size(),
              count(with));
  ASSERT_EQ(with.size(), alone.size());  // the touched cap keeps some, and only it loses any
  int changed = 0;
  for (std::size_t g = 0; g < alone.size(); ++g)
    if (with[g].s_vox.size() != alone[g].s_vox.size()) {
      ++changed;
      EXPECT_LT(with[g].s_vox.size(), alone[g].s_vox.size() * 9 / 10);
      EXPECT_GT(with[g].s_vox.size(), 0u);
    }
  EXPECT_EQ(changed, 1);
  // a foreign mask over the whole crop leaves nothing; over none, everything; a crop offset moves the samples with it
  Mask all(a.grey.shape());
  for (index_t i = 0; i < all.size(); ++i) all.data()[i] = 1;
  EXPECT_EQ(count(edge_samples(a.grey.view(), Offset{}, all.view(), body, {}, eo)), 0u);
  // the same crop placed at z = 5 of a larger volume (its first 5 slices not in the crop), the body moved with it
  const index_t cut = 5;
  Volume<std::uint16_t> big(Shape{a.grey.nz() + cut, a.grey.ny(), a.grey.nx()}, std::uint16_t(6000));
  std::copy(a.grey.data(), a.grey.data() + a.grey.size(), big.data() + cut * a.grey.ny() * a.grey.nx());
  VolumeView<const std::uint16_t> sub(big.data() + cut * a.grey.ny() * a.grey.nx(), a.grey.shape(), a.grey.nx(),
                                      a.grey.nx() * a.grey.ny(), a.grey.spacing(), Offset{});
  Pose moved_pose = pose;
  moved_pose.centre_vox.z() += double(cut);
  const std::vector<EdgeSamples> moved =
      edge_samples(sub, Offset{cut, 0, 0}, MaskView{}, body_from_pose(0, moved_pose, shape, 1.0), {}, eo);
  ASSERT_EQ(moved.size(), alone.size());
  for (std::size_t g = 0; g < alone.size(); ++g) EXPECT_EQ(moved[g].grey, alone[g].grey) << "cap " << g;
  // every sample of the lone particle within the band
  for (const EdgeSamples& g : alone)
    for (float s : g.s_vox) {
      EXPECT_LE(s, eo.band_vox + 1e-5);
      EXPECT_GE(s, -std::min(eo.band_vox, eo.inside_fraction * 5.0) - 1e-5);
    }
  // thinning keeps about max_samples
  eo.max_samples = 2000;
  const std::size_t thin = count(edge_samples(a.grey.view(), Offset{}, MaskView{}, body, {}, eo));
  EXPECT_GT(thin, 900u);
  EXPECT_LE(thin, 2000u);
}

// The ball profile's derivatives against central differences, and the fit on exact blurred-ball profiles (caps of
// radius 4, start 50 % off): σ_e to 1e-4.
TEST(EdgeProfile, BallProfileDerivativesAndExactBalls) {
  for (double r : {0.0, 4.0, 12.0})
    for (double s : {-3.0, -0.5, 0.0, 0.7, 3.5})
      for (double sig : {0.6, 1.3, 2.2}) {
        const double h = 1e-6, shift = 0.2;
        const EdgeProfileValue v = edge_profile_value(s, shift, sig, r);
        const double dd = (edge_profile_value(s, shift + h, sig, r).F - edge_profile_value(s, shift - h, sig, r).F) / (2 * h);
        const double ds = (edge_profile_value(s, shift, sig + h, r).F - edge_profile_value(s, shift, sig - h, r).F) / (2 * h);
        EXPECT_NEAR(v.dF_dshift, dd, 1e-6) << r << " " << s << " " << sig;
        EXPECT_NEAR(v.dF_dsigma, ds, 1e-6) << r << " " << s << " " << sig;
        EXPECT_GE(v.F, -1e-12);
        EXPECT_LE(v.F, 1 + 1e-12);
      }
  // a ball's profile at its centre: the fraction of the Gaussian inside radius R (Maxwell's CDF)
  const double R = 2.0, sg = 1.0, chi = std::erf(R / (sg * std::sqrt(2.0))) -
                                          std::sqrt(2 / M_PI) * R / sg * std::exp(-R * R / (2 * sg * sg));
  EXPECT_NEAR(edge_profile_value(-R + 1e-4, 0.0, sg, R).F, chi, 1e-3);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> us(-3.2, 4.5);
  std::vector<EdgeSamples> caps(12);
  for (std::size_t i = 0; i < caps.size(); ++i) {
    caps[i].ball_radius_vox = 4.0;
    caps[i].particle = std::int64_t(i / 6);
    for (int q = 0; q < 300; ++q) {
      const double s = us(rng);
      caps[i].s_vox.push_back(float(s));
      caps[i].grey.push_back(float(6000 + 20000 * edge_profile_value(s, 0.1, 1.6, 4.0).F));
    }
  }
  EdgeWidthOptions o;
  o.start_edge_sigma_vox = 1.04;
  const EdgeWidthFit f = fit_edge_width(caps, o);
  ASSERT_TRUE(f.measured());
  EXPECT_TRUE(f.converged);
  EXPECT_NEAR(f.edge_sigma_vox, 1.6, 1e-3);  // float grey: 1e-3 of σ_e is what float rounding leaves
  EXPECT_NEAR(f.median_shift_vox, 0.1, 1e-3);
  EXPECT_EQ(f.particles, 2u);
  EXPECT_EQ(f.profiles, 12u);
}

// ct analyze reports the measured edge width: the data-synthetic pour, rendered at PSF σ = 1, gives 1 within 0.1;
// --no-edge-width leaves it out and the report says so.
TEST(EdgeProfile, AnalyzeReportsTheScansEdgeWidth) {
  test::TempDir tmp;
  const std::string scene = std::string(CT_SOURCE_DIR) + "/data-synthetic/pour-a3.3/volume.raw";
  std::string log;
  ASSERT_EQ(test::ct_cli("analyze " + scene + " --out " + (tmp / "a").string() + " --d-mm 3 --L-mm 9.9", &log), 0)
      << log;
  const auto j = nlohmann::json::parse(test::slurp(tmp / "a" / "report.json"));
  ASSERT_TRUE(j["edge_width"].is_object()) << j.dump(1);
  const double psf = j["edge_width"]["psf_sigma_vox"].get<double>();
  std::printf("pour-a3.3: measured PSF σ %.3f ± %.3f from %d particles\n", psf,
              j["edge_width"]["edge_sigma_sd_vox"].get<double>(), j["edge_width"]["particles"].get<int>());
  EXPECT_NEAR(psf, 1.0, 0.1);
  EXPECT_GE(j["edge_width"]["particles"].get<int>(), 10);
  EXPECT_EQ(j["edge_width"]["assumed_psf_sigma_vox"].get<double>(), 1.0);
  ASSERT_EQ(test::ct_cli("analyze " + scene + " --out " + (tmp / "b").string() +
                             " --d-mm 3 --L-mm 9.9 --no-edge-width --no-contacts",
                         &log),
            0)
      << log;
  const auto k = nlohmann::json::parse(test::slurp(tmp / "b" / "report.json"));
  EXPECT_TRUE(k["edge_width"].is_null());
  EXPECT_FALSE(k["parameters"]["edge_width"].get<bool>());
  // the same pour rendered at PSF σ = 1.8, analysed with the default σ = 1: the report measures 1.8 and says so
  const std::string scene_json = std::string(CT_SOURCE_DIR) + "/data-synthetic/pour-a3.3/scene.json";
  ASSERT_EQ(test::ct_cli("synth " + scene_json + " --out " + (tmp / "r").string() +
                             " --blur-vox 1.8 --noise 0.1 --seed 2",
                         &log),
            0)
      << log;
  ASSERT_EQ(test::ct_cli("analyze " + (tmp / "r" / "volume.raw").string() + " --out " + (tmp / "c").string() +
                             " --d-mm 3 --L-mm 9.9 --no-contacts --no-analyses",
                         &log),
            0)
      << log;
  const auto m = nlohmann::json::parse(test::slurp(tmp / "c" / "report.json"));
  ASSERT_TRUE(m["edge_width"].is_object()) << m.dump(1);
  const double blurred = m["edge_width"]["psf_sigma_vox"].get<double>();
  std::printf("pour-a3.3 at σ 1.8: measured PSF σ %.3f\n", blurred);
  EXPECT_NEAR(blurred, 1.8, 0.15);
  EXPECT_NE(m.dump().find("--psf-sigma-vox"), std::string::npos) << "the report should name the matching option";
}
