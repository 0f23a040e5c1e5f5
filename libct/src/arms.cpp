// Arms and bend angles. Method and conventions: see ct/arms.hpp.
#include "ct/arms.hpp"

#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "ct/distance.hpp"
#include "ct/error.hpp"
#include "ct/units.hpp"

namespace ct {

namespace {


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

WeightedPoints arm_grey_points(VolumeView<const std::uint16_t> grey,
                               const std::vector<Eigen::Vector3d>& core_points_vox, const Eigen::Vector3d& centre_vox,
                               const Eigen::Matrix3d& R, const StarShape& shape, const Spacing& sp, double radius_vox,
                               double background, double particle, const ArmOptions& o,
                               VolumeView<const std::uint32_t> labels, std::uint32_t label, MaskView exclude) {
  o.validate();
  if (!(radius_vox > 0) || !std::isfinite(radius_vox))
    throw ParameterError(fmt::format("arm_grey_points: radius_vox must be finite and > 0, found {}", radius_vox));
  if (!centre_vox.allFinite() || !R.allFinite()) throw ParameterError("arm_grey_points: pose is not finite");
  const bool use_labels = labels.size() > 0;
  if (use_labels && !(labels.shape() == grey.shape() && labels.offset() == grey.offset()))
    throw ParameterError("arm_grey_points: label crop " + to_string(labels.shape()) +
                         " must have the grey crop's shape and offset");
  const bool use_exclude = exclude.size() > 0;
  if (use_exclude && !(exclude.shape() == grey.shape() && exclude.offset() == grey.offset()))
    throw ParameterError("arm_grey_points: exclude mask " + to_string(exclude.shape()) +
                         " must have the grey crop's shape and offset");
  WeightedPoints out;
  if (shape.is_sphere() || core_points_vox.empty() || grey.size() == 0) return out;
  const Eigen::Vector3d s(sp.x_mm, sp.y_mm, sp.z_mm);
  const double vox_mm = sp.x_mm, bin_mm = (o.bin_vox > 0 ? o.bin_vox : 1.0) * vox_mm, rad = radius_vox * vox_mm;
  const FitRange range = arm_fit_range(shape, o);
  const double r0 = range.from_mm, r1 = range.to_mm;
  const auto nb = static_cast<std::size_t>(std::floor((r1 - r0) / bin_mm)) + 1;
  if (nb > 10'000'000) throw ParameterError("arm_grey_points: too many bins over the fit range");
  const int na = shape.n_arms();
  std::vector<Eigen::Vector3d> u0(static_cast<std::size_t>(na));
  for (int a = 0; a < na; ++a)
    u0[static_cast<std::size_t>(a)] = (R * shape.arms[static_cast<std::size_t>(a)]).normalized();
  const Eigen::Vector3d c_mm = centre_vox.cwiseProduct(s);
  auto assign = [&](const Eigen::Vector3d& p, double& t) {
    int best = 0;
    t = -std::numeric_limits<double>::infinity();
    for (int a = 0; a < na; ++a) {
      const double dd = p.dot(u0[static_cast<std::size_t>(a)]);
      if (dd > t) {
        t = dd;
        best = a;
      }
    }
    return best;
  };
  // the core's centreline: bin centroids of the core points, smoothed over ±2 bins, empty bins interpolated
  std::vector<std::vector<Bin>> bins(static_cast<std::size_t>(na), std::vector<Bin>(nb));
  const Offset& off = grey.offset();
  double core_sum = 0;
  index_t core_n = 0;
  for (const auto& q : core_points_vox) {
    const Eigen::Vector3d p = q.cwiseProduct(s) - c_mm;
    const index_t i = std::llround(q.z()) - off.z, j = std::llround(q.y()) - off.y, k = std::llround(q.x()) - off.x;
    if (grey.in_bounds(i, j, k)) {
      core_sum += grey(i, j, k);
      ++core_n;
    }
    double t;
    const auto A = static_cast<std::size_t>(assign(p, t));
    if (t < r0 || t > r1) continue;
    Bin& b = bins[A][std::min(nb - 1, static_cast<std::size_t>((t - r0) / bin_mm))];
    b.sum += p;
    b.w += 1;
    ++b.n;
  }
  if (std::isnan(particle)) {
    if (core_n == 0) throw ParameterError("arm_grey_points: no core point inside the grey crop");
    particle = core_sum / double(core_n);
  }
  if (std::isnan(background)) {  // the median of a stride-3 sample of the crop: mostly background in a star's box
    std::vector<std::uint16_t> v;
    for (index_t i = 0; i < grey.nz(); i += 3)
      for (index_t j = 0; j < grey.ny(); j += 3)
        for (index_t k = 0; k < grey.nx(); k += 3) v.push_back(grey(i, j, k));
    std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
    background = v[v.size() / 2];
  }
  if (!(particle != background) || !std::isfinite(particle) || !std::isfinite(background))
    throw ParameterError(
        fmt::format("arm_grey_points: levels particle {} and background {} must differ", particle, background));
  out.background = background;
  out.particle = particle;
  const double inv = 1.0 / (particle - background);
  {  // the discs' volume over the fit range, so that the point lists grow once (a paper-size particle: ~1.5 M)
    const double vox3 = sp.x_mm * sp.y_mm * sp.z_mm;
    const auto expect = static_cast<std::size_t>(1.1 * na * std::numbers::pi * rad * rad * (r1 - r0) / vox3) + 16;
    out.points_vox.reserve(std::min<std::size_t>(expect, 1u << 27));
    out.weights.reserve(std::min<std::size_t>(expect, 1u << 27));
  }
  for (int a = 0; a < na; ++a) {
    const auto A = static_cast<std::size_t>(a);
    const Eigen::Vector3d& u = u0[A];
    std::vector<Eigen::Vector3d> cen(nb);
    std::vector<char> have(nb, 0);
    for (std::size_t k = 0; k < nb; ++k) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      double w = 0;
      for (std::size_t m = k >= 2 ? k - 2 : 0; m <= std::min(nb - 1, k + 2); ++m) {
        sum += bins[A][m].sum;
        w += bins[A][m].w;
      }
      if (w > 0) {
        cen[k] = sum / w;
        have[k] = 1;
      }
    }
    for (std::size_t k = 0; k < nb; ++k) {
      if (!have[k]) continue;  // no core near this bin: the arm is missing there
      // bin slab [tlo, thi) along u, disc of radius rad around the centreline point, ⟂ u
      const double tlo = r0 + double(k) * bin_mm, thi = std::min(r1, tlo + bin_mm);
      const Eigen::Vector3d ck = cen[k] + (0.5 * (tlo + thi) - cen[k].dot(u)) * u;  // on the slab's mid-plane
      Eigen::Vector3d lo_mm, hi_mm;
      for (int d = 0; d < 3; ++d) {
        const double e = rad * std::sqrt(std::max(0.0, 1 - u[d] * u[d])) + 0.5 * (thi - tlo) * std::abs(u[d]) + 1e-9;
        lo_mm[d] = ck[d] - e;
        hi_mm[d] = ck[d] + e;
      }
      const Eigen::Vector3d lo_v = (lo_mm + c_mm).cwiseQuotient(s), hi_v = (hi_mm + c_mm).cwiseQuotient(s);
      const index_t i0 = std::max<index_t>(0, index_t(std::ceil(lo_v.z())) - off.z),
                    i1 = std::min<index_t>(grey.nz() - 1, index_t(std::floor(hi_v.z())) - off.z);
      const index_t j0 = std::max<index_t>(0, index_t(std::ceil(lo_v.y())) - off.y),
                    j1 = std::min<index_t>(grey.ny() - 1, index_t(std::floor(hi_v.y())) - off.y);
      for (index_t i = i0; i <= i1; ++i)
        for (index_t j = j0; j <= j1; ++j) {
          // p(x) = p0 + x·sx·e_x (x = crop column index); solve t(x) ∈ [tlo, thi) and perp²(x) ≤ rad² for x
          const Eigen::Vector3d p0 =
              Eigen::Vector3d(double(off.x), double(j + off.y), double(i + off.z)).cwiseProduct(s) - c_mm;
          const double sx = s.x();
          double xlo = 0, xhi = double(grey.nx() - 1);
          const double t0 = p0.dot(u), dt = sx * u.x();
          if (std::abs(dt) > 0) {
            const double a1 = (tlo - t0) / dt, a2 = (thi - t0) / dt;
            xlo = std::max(xlo, std::min(a1, a2));
            xhi = std::min(xhi, std::max(a1, a2));
          } else if (t0 < tlo || t0 >= thi) {
            continue;
          }
          const Eigen::Vector3d q0 = p0 - ck;
          const Eigen::Vector3d q0p = q0 - q0.dot(u) * u, ep = sx * (Eigen::Vector3d::UnitX() - u.x() * u);
          const double qa = ep.squaredNorm(), qb = 2 * q0p.dot(ep), qc = q0p.squaredNorm() - rad * rad;
          if (qa > 0) {
            const double disc = qb * qb - 4 * qa * qc;
            if (disc < 0) continue;
            const double sq = std::sqrt(disc);
            xlo = std::max(xlo, (-qb - sq) / (2 * qa));
            xhi = std::min(xhi, (-qb + sq) / (2 * qa));
          } else if (qc > 0) {
            continue;
          }
          const index_t k0 = std::max<index_t>(0, index_t(std::ceil(xlo - 1e-9))),
                        k1 = std::min<index_t>(grey.nx() - 1, index_t(std::floor(xhi + 1e-9)));
          for (index_t kx = k0; kx <= k1; ++kx) {
            const Eigen::Vector3d p = p0 + double(kx) * sx * Eigen::Vector3d::UnitX();
            const double t = p.dot(u);
            if (t < tlo || t >= thi + (k + 1 == nb ? 1e-12 : 0.0)) continue;  // exact slab test (rounding at ends)
            double tb;
            if (assign(p, tb) != a) continue;  // the same arm assignment as fit_arms: no voxel counted twice
            if ((p - ck - (p - ck).dot(u) * u).squaredNorm() > rad * rad) continue;
            if (use_labels) {
              const std::uint32_t l = labels(i, j, kx);
              if (l != 0 && l != label) continue;
            }
            if (use_exclude && exclude(i, j, kx)) continue;
            const double w = std::clamp((grey(i, j, kx) - background) * inv, 0.0, 1.0);
            if (!(w > 0)) continue;
            out.points_vox.emplace_back(double(kx + off.x), double(j + off.y), double(i + off.z));
            out.weights.push_back(w);
          }
        }
    }
  }
  return out;
}

}  // namespace ct
