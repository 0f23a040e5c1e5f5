// Arms and bend angles. Method and conventions: see ct/arms.hpp.
#include "ct/arms.hpp"

#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "ct/distance.hpp"
#include "ct/error.hpp"

namespace ct {

namespace {

constexpr double kRad2Deg = 180.0 / std::numbers::pi;

void add_flag(std::string& f, const std::string& x) {
  if (!f.empty()) f += "|";
  f += x;
}

// One bin of an arm: the weighted sum of its points.
struct Bin {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double w = 0;
  index_t n = 0;
};

struct LineFit {
  Eigen::Vector3d m = Eigen::Vector3d::Zero(), u = Eigen::Vector3d::Zero();
  double rms = 0, sigma_u = 0;
  bool ok = false;
};

// Weighted TLS line through q (weights w, only where use[i]), oriented along +`outward`.
LineFit tls(const std::vector<Eigen::Vector3d>& q, const std::vector<double>& w, const std::vector<char>& use,
            const Eigen::Vector3d& outward) {
  LineFit f;
  double W = 0;
  index_t n = 0;
  for (std::size_t i = 0; i < q.size(); ++i)
    if (use[i]) {
      f.m += w[i] * q[i];
      W += w[i];
      ++n;
    }
  if (n < 3 || !(W > 0)) return f;
  f.m /= W;
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < q.size(); ++i)
    if (use[i]) C += w[i] * (q[i] - f.m) * (q[i] - f.m).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  const Eigen::Vector3d ev = es.eigenvalues();
  if (!(ev(2) > 0) || !(ev(2) > ev(1))) return f;  // no spread, or no unique principal axis
  f.u = es.eigenvectors().col(2).normalized();
  if (f.u.dot(outward) < 0) f.u = -f.u;
  double e2 = 0, t2 = 0, tmean = 0;
  for (std::size_t i = 0; i < q.size(); ++i)
    if (use[i]) tmean += (q[i] - f.m).dot(f.u);
  tmean /= static_cast<double>(n);
  for (std::size_t i = 0; i < q.size(); ++i)
    if (use[i]) {
      const Eigen::Vector3d r = q[i] - f.m;
      const double t = r.dot(f.u);
      e2 += (r - t * f.u).squaredNorm();
      t2 += (t - tmean) * (t - tmean);
    }
  f.rms = std::sqrt(e2 / static_cast<double>(n));
  f.sigma_u = t2 > 0 ? std::sqrt(e2 / (2.0 * static_cast<double>(n - 2)) / t2) : 0.5 * std::numbers::pi;
  f.ok = t2 > 0;
  return f;
}

}  // namespace

void ArmOptions::validate() const {
  auto bad = [](const char* name, double v, const char* want) {
    throw ParameterError(fmt::format("arm option {} must be {}, found {}", name, want, v));
  };
  if (!(fit_from_d >= 0) || !std::isfinite(fit_from_d)) bad("fit_from_d", fit_from_d, "finite and >= 0");
  if (!(fit_to_h > 0) || !std::isfinite(fit_to_h)) bad("fit_to_h", fit_to_h, "finite and > 0");
  if (!std::isfinite(fit_from_mm)) bad("fit_from_mm", fit_from_mm, "finite");
  if (!std::isfinite(fit_to_mm)) bad("fit_to_mm", fit_to_mm, "finite");
  if (fit_from_mm >= 0 && fit_to_mm >= 0 && !(fit_to_mm > fit_from_mm))
    throw ParameterError(
        fmt::format("arm options fit_to_mm ({}) must exceed fit_from_mm ({})", fit_to_mm, fit_from_mm));
  if (!(bin_vox >= 0) || !std::isfinite(bin_vox)) bad("bin_vox", bin_vox, "finite and >= 0");
  if (min_bins < 3) bad("min_bins", min_bins, ">= 3");
  if (!(trim_sigma > 0)) bad("trim_sigma", trim_sigma, "> 0");
  if (!(trim_floor_vox >= 0)) bad("trim_floor_vox", trim_floor_vox, ">= 0");
  if (trim_iterations < 0) bad("trim_iterations", trim_iterations, ">= 0");
}

bool BendResult::ok() const {
  return std::all_of(arms.begin(), arms.end(), [](const ArmFit& a) { return a.ok; });
}

double bend_angle_deg(const Eigen::Vector3d& u, const Eigen::Vector3d& v) {
  return std::asin(std::clamp(u.dot(v), -1.0, 1.0)) * kRad2Deg;
}

FitRange arm_fit_range(const StarShape& shape, const ArmOptions& o) {
  const double h = shape.arm_half_length_mm();
  FitRange r;
  r.from_mm = o.fit_from_mm >= 0 ? o.fit_from_mm : o.fit_from_d * shape.d_mm;
  r.to_mm = o.fit_to_mm >= 0 ? o.fit_to_mm : o.fit_to_h * h;
  if (o.fit_from_mm < 0 && o.fit_to_mm < 0 && !(r.to_mm > r.from_mm)) {
    r.from_mm = 0;
    r.to_mm = h;
    r.short_arms = true;
  }
  return r;
}

BendResult fit_arms(const std::vector<Eigen::Vector3d>& points_vox, const Eigen::Vector3d& centre_vox,
                    const Eigen::Matrix3d& R, const StarShape& shape, const Spacing& sp, const ArmOptions& o,
                    std::span<const double> weights) {
  o.validate();
  if (!weights.empty() && weights.size() != points_vox.size())
    throw ParameterError(fmt::format("fit_arms: {} weights for {} points", weights.size(), points_vox.size()));
  if (!centre_vox.allFinite()) throw ParameterError("fit_arms: centre_vox is not finite");
  if (!R.allFinite()) throw ParameterError("fit_arms: rotation R is not finite");
  if (!(sp.x_mm > 0 && sp.y_mm > 0 && sp.z_mm > 0))
    throw ParameterError(
        fmt::format("fit_arms: spacing must be > 0, found ({}, {}, {}) mm", sp.z_mm, sp.y_mm, sp.x_mm));

  BendResult res;
  res.bend_sigma_deg.fill(kUnmeasuredSigmaDeg);
  const Eigen::Vector3d s(sp.x_mm, sp.y_mm, sp.z_mm);
  const double vox_mm = sp.x_mm;
  if (shape.is_sphere()) {
    add_flag(res.flags, "sphere");
    return res;
  }
  const FitRange range = arm_fit_range(shape, o);
  res.fit_from_mm = range.from_mm;
  res.fit_to_mm = range.to_mm;
  res.fit_from_vox = range.from_mm / vox_mm;
  res.fit_to_vox = range.to_mm / vox_mm;
  if (range.short_arms) add_flag(res.flags, "short_arms");

  const int na = shape.n_arms();
  std::vector<Eigen::Vector3d> u0(static_cast<std::size_t>(na));
  for (int a = 0; a < na; ++a)
    u0[static_cast<std::size_t>(a)] = (R * shape.arms[static_cast<std::size_t>(a)]).normalized();

  // 1-4: lab mm relative to the centre, assignment by angle, radial range, bins along the pose direction.
  const Eigen::Vector3d c_mm = centre_vox.cwiseProduct(s);
  const double bin_mm = o.bin_vox * vox_mm;
  const double r0 = range.from_mm, r1 = range.to_mm;
  // bins [r0 + k·bin, r0 + (k+1)·bin), k = 0 … nb − 1 (the last one may be partial; t = r1 falls in it)
  const std::size_t nb = bin_mm > 0 ? static_cast<std::size_t>(std::floor((r1 - r0) / bin_mm)) + 1 : 0;
  if (nb > 10'000'000)
    throw ParameterError(
        fmt::format("arm option bin_vox = {} gives {} bins over the fit range; use a wider bin", o.bin_vox, nb));
  std::vector<std::vector<Bin>> bins(static_cast<std::size_t>(na), std::vector<Bin>(nb));
  std::vector<std::vector<Eigen::Vector3d>> raw(static_cast<std::size_t>(na));
  std::vector<std::vector<double>> raw_w(static_cast<std::size_t>(na));
  for (std::size_t i = 0; i < points_vox.size(); ++i) {
    const double w = weights.empty() ? 1.0 : weights[i];
    if (!(w > 0)) continue;
    const Eigen::Vector3d p = points_vox[i].cwiseProduct(s) - c_mm;
    int best = 0;
    double bd = -std::numeric_limits<double>::infinity();
    for (int a = 0; a < na; ++a) {
      const double dd = p.dot(u0[static_cast<std::size_t>(a)]);
      if (dd > bd) {
        bd = dd;
        best = a;
      }
    }
    if (bd < r0 || bd > r1) continue;  // t = p · u⁰ (the largest projection is the smallest angle)
    const auto A = static_cast<std::size_t>(best);
    if (bin_mm > 0) {
      const auto k = std::min(nb - 1, static_cast<std::size_t>((bd - r0) / bin_mm));
      Bin& b = bins[A][k];
      b.sum += w * p;
      b.w += w;
      ++b.n;
    } else {
      raw[A].push_back(p);
      raw_w[A].push_back(w);
    }
  }

  // 5-7: per arm, the weighted TLS line of the bin centroids, with trimming.
  res.arms.resize(static_cast<std::size_t>(na));
  for (int a = 0; a < na; ++a) {
    const auto A = static_cast<std::size_t>(a);
    std::vector<Eigen::Vector3d> q;
    std::vector<double> w;
    std::vector<index_t> cnt;
    if (bin_mm > 0) {
      for (const Bin& b : bins[A]) {
        if (b.n == 0 || !(b.w > 0)) continue;
        q.push_back(b.sum / b.w);
        w.push_back(b.w);
        cnt.push_back(b.n);
      }
    } else {
      q = raw[A];
      w = raw_w[A];
      cnt.assign(q.size(), 1);
    }
    std::vector<char> use(q.size(), 1);
    ArmFit& af = res.arms[A];
    LineFit f;
    if (static_cast<int>(q.size()) >= o.min_bins) {
      f = tls(q, w, use, u0[A]);
      for (int it = 0; it < o.trim_iterations && f.ok; ++it) {
        const double lim = std::max(o.trim_sigma * f.rms, o.trim_floor_vox * vox_mm);
        bool changed = false;
        for (std::size_t i = 0; i < q.size(); ++i) {
          if (!use[i]) continue;
          const Eigen::Vector3d r = q[i] - f.m;
          if ((r - r.dot(f.u) * f.u).norm() > lim) {
            use[i] = 0;
            changed = true;
          }
        }
        if (!changed) break;
        if (std::count(use.begin(), use.end(), 1) < o.min_bins) {
          f.ok = false;
          break;
        }
        f = tls(q, w, use, u0[A]);
      }
    }
    for (std::size_t i = 0; i < q.size(); ++i)
      if (use[i]) {
        af.n_points += cnt[i];
        ++af.n_bins;
      }
    if (f.ok) {
      af.ok = true;
      af.dir = f.u;
      af.point_vox = (f.m + c_mm).cwiseQuotient(s);
      af.rms_vox = f.rms / vox_mm;
      af.dir_sigma_rad = f.sigma_u;
    } else {
      af.ok = false;
      af.dir = u0[A];
      af.point_vox = centre_vox;
      af.dir_sigma_rad = 0.5 * std::numbers::pi;
      add_flag(res.flags, fmt::format("arm{}_unfitted", a));
    }
    af.angle_to_pose_deg = std::acos(std::clamp(af.dir.dot(u0[A]), -1.0, 1.0)) * kRad2Deg;
  }

  if (na != 6) {
    add_flag(res.flags, "not_hexapod");
    return res;
  }
  for (std::size_t k = 0; k < kHexapodArmPairs.size(); ++k) {
    const auto [a, b] = kHexapodArmPairs[k];
    const ArmFit& fa = res.arms[static_cast<std::size_t>(a)];
    const ArmFit& fb = res.arms[static_cast<std::size_t>(b)];
    res.bend_deg[k] = bend_angle_deg(fa.dir, fb.dir);
    res.bend_sigma_deg[k] =
        fa.ok && fb.ok ? std::hypot(fa.dir_sigma_rad, fb.dir_sigma_rad) * kRad2Deg : kUnmeasuredSigmaDeg;
    res.theta_sum_deg += std::abs(res.bend_deg[k]);
  }
  return res;
}

std::vector<Eigen::Vector3d> mask_points_vox(MaskView m) {
  std::vector<Eigen::Vector3d> out;
  const Offset& o = m.offset();
  for (index_t i = 0; i < m.nz(); ++i)
    for (index_t j = 0; j < m.ny(); ++j) {
      const std::uint8_t* r = m.row(i, j);
      for (index_t k = 0; k < m.nx(); ++k)
        if (r[k]) out.emplace_back(double(k + o.x), double(j + o.y), double(i + o.z));
    }
  return out;
}

std::vector<Eigen::Vector3d> label_points_vox(VolumeView<const std::uint32_t> m, std::uint32_t label) {
  std::vector<Eigen::Vector3d> out;
  const Offset& o = m.offset();
  for (index_t i = 0; i < m.nz(); ++i)
    for (index_t j = 0; j < m.ny(); ++j) {
      const std::uint32_t* r = m.row(i, j);
      for (index_t k = 0; k < m.nx(); ++k)
        if (r[k] == label) out.emplace_back(double(k + o.x), double(j + o.y), double(i + o.z));
    }
  return out;
}

WeightedPoints particle_grey_points(VolumeView<const std::uint16_t> grey, MaskView core, double margin_vox,
                                    double background, double particle, MaskView others) {
  if (!(grey.shape() == core.shape()))
    throw ParameterError("particle_grey_points: grey crop " + to_string(grey.shape()) + " and core crop " +
                         to_string(core.shape()) + " differ in shape");
  const bool has_others = others.size() > 0;
  if (has_others && !(others.shape() == core.shape()))
    throw ParameterError("particle_grey_points: others crop " + to_string(others.shape()) + " and core crop " +
                         to_string(core.shape()) + " differ in shape");
  if (!(margin_vox >= 0) || !std::isfinite(margin_vox))
    throw ParameterError(fmt::format("particle_grey_points: margin_vox must be finite and >= 0, found {}", margin_vox));
  // distance (voxels) of every voxel to the nearest core voxel: the EDT of the complement of the core
  Mask outside(core.shape()), outside_others(has_others ? core.shape() : Shape{});
  index_t n_core = 0, n_others = 0;
  double core_sum = 0;
  for (index_t i = 0; i < core.nz(); ++i)
    for (index_t j = 0; j < core.ny(); ++j)
      for (index_t k = 0; k < core.nx(); ++k) {
        const bool c = core(i, j, k) != 0;
        outside(i, j, k) = !c;
        if (c) {
          ++n_core;
          core_sum += grey(i, j, k);
        }
        if (has_others) {
          const bool oc = others(i, j, k) != 0 && !c;
          outside_others(i, j, k) = !oc;
          n_others += oc;
        }
      }
  WeightedPoints out;
  if (n_core == 0) return out;
  const Volume<float> dist = distance_transform(outside, Spacing{});
  // with no other core the EDT is +inf everywhere: use none
  const Volume<float> dist_o = n_others > 0 ? distance_transform(outside_others, Spacing{}) : Volume<float>();
  auto mine = [&](index_t i, index_t j, index_t k) {
    return dist(i, j, k) <= margin_vox && (n_others == 0 || dist(i, j, k) <= dist_o(i, j, k));
  };
  if (std::isnan(particle)) particle = core_sum / double(n_core);
  if (std::isnan(background)) {
    std::vector<std::uint16_t> far;
    const double lim = margin_vox + 2;
    for (index_t i = 0; i < core.nz(); ++i)
      for (index_t j = 0; j < core.ny(); ++j)
        for (index_t k = 0; k < core.nx(); ++k)
          if (dist(i, j, k) > lim && (n_others == 0 || dist_o(i, j, k) > lim)) far.push_back(grey(i, j, k));
    if (far.empty())
      throw ParameterError(fmt::format(
          "particle_grey_points: no background in the crop (no voxel farther than {} voxels from the cores); pad the "
          "crop or give the levels",
          lim));
    std::nth_element(far.begin(), far.begin() + static_cast<std::ptrdiff_t>(far.size() / 2), far.end());
    background = far[far.size() / 2];
  }
  if (!(particle != background) || !std::isfinite(particle) || !std::isfinite(background))
    throw ParameterError(
        fmt::format("particle_grey_points: levels particle {} and background {} must differ", particle, background));
  out.background = background;
  out.particle = particle;
  const double inv = 1.0 / (particle - background);
  const Offset& o = grey.offset();
  for (index_t i = 0; i < core.nz(); ++i)
    for (index_t j = 0; j < core.ny(); ++j)
      for (index_t k = 0; k < core.nx(); ++k) {
        if (!mine(i, j, k)) continue;
        const double w = std::clamp((grey(i, j, k) - background) * inv, 0.0, 1.0);
        if (!(w > 0)) continue;
        out.points_vox.emplace_back(double(k + o.x), double(j + o.y), double(i + o.z));
        out.weights.push_back(w);
      }
  return out;
}

WeightedPoints particle_grey_points(VolumeView<const std::uint16_t> grey, VolumeView<const std::uint32_t> labels,
                                    std::uint32_t label, double margin_vox, double background, double particle) {
  if (!(grey.shape() == labels.shape()))
    throw ParameterError("particle_grey_points: grey crop " + to_string(grey.shape()) + " and label crop " +
                         to_string(labels.shape()) + " differ in shape");
  Mask core(labels.shape()), others(labels.shape());
  for (index_t i = 0; i < labels.nz(); ++i)
    for (index_t j = 0; j < labels.ny(); ++j)
      for (index_t k = 0; k < labels.nx(); ++k) {
        const std::uint32_t v = labels(i, j, k);
        core(i, j, k) = v == label;
        others(i, j, k) = v != 0 && v != label;
      }
  return particle_grey_points(grey, core.view(), margin_vox, background, particle, others.view());
}

}  // namespace ct
