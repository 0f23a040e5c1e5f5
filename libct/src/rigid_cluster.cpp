// Rigid cluster, cluster shape, profiles and fabric — see ct/rigid_cluster.hpp for the definitions and tie rules.
#include "ct/rigid_cluster.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>
#include <string>
#include <unordered_map>

#include "ct/error.hpp"

namespace ct {
namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double mean_or_nan(double sum, std::size_t n) { return n ? sum / static_cast<double>(n) : kNaN; }

// Eigen's ascending eigen-decomposition reordered descending, each axis signed so its largest |component| is > 0.
void descending_axes(const Eigen::Matrix3d& m, Eigen::Vector3d& values, Eigen::Matrix3d& axes) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(m);
  for (int k = 0; k < 3; ++k) {
    values[k] = es.eigenvalues()[2 - k];
    Eigen::Vector3d v = es.eigenvectors().col(2 - k);
    Eigen::Index imax = 0;
    v.cwiseAbs().maxCoeff(&imax);
    if (v[imax] < 0) v = -v;
    axes.col(k) = v;
  }
}
}  // namespace

double theta_sum_deg(const std::array<double, 12>& bend_deg) {
  double s = 0;
  for (double b : bend_deg) s += std::abs(b);
  return s;
}

std::vector<double> theta_against_reference_deg(std::span<const ParticleBends> scan,
                                                std::span<const ParticleBends> reference, ThetaRule rule) {
  std::unordered_map<std::int64_t, std::size_t> ref;
  ref.reserve(reference.size());
  for (std::size_t i = 0; i < reference.size(); ++i)
    if (!ref.emplace(reference[i].id, i).second)
      throw ParameterError("reference: duplicate particle id " + std::to_string(reference[i].id));
  std::vector<double> out;
  out.reserve(scan.size());
  for (const ParticleBends& p : scan) {
    const auto it = ref.find(p.id);
    if (it == ref.end()) {
      out.push_back(kNaN);
      continue;
    }
    const auto& r = reference[it->second].bend_deg;
    if (rule == ThetaRule::paper_abs_sum_difference) {
      out.push_back(std::abs(theta_sum_deg(p.bend_deg) - theta_sum_deg(r)));
    } else {
      double s = 0;
      for (std::size_t q = 0; q < 12; ++q) s += std::abs(p.bend_deg[q] - r[q]);
      out.push_back(s);
    }
  }
  return out;
}

std::vector<Member> select_rigid_cluster(std::span<const std::int64_t> ids, std::span<const double> theta_deg,
                                         double q_percent) {
  if (ids.size() != theta_deg.size()) throw ParameterError("select_rigid_cluster: ids and theta_deg differ in length");
  if (!(q_percent >= 0 && q_percent <= 100)) throw ParameterError("q_percent must be in [0, 100]");
  std::vector<Member> member(theta_deg.size(), Member::unranked);
  std::vector<std::size_t> order;
  for (std::size_t i = 0; i < theta_deg.size(); ++i)
    if (std::isfinite(theta_deg[i])) order.push_back(i);
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    if (theta_deg[a] != theta_deg[b]) return theta_deg[a] > theta_deg[b];
    return ids[a] < ids[b];
  });
  const auto n_c = std::min(
      order.size(), static_cast<std::size_t>(std::floor(q_percent / 100.0 * static_cast<double>(order.size()) + 0.5)));
  for (std::size_t k = 0; k < order.size(); ++k) member[order[k]] = k < n_c ? Member::cluster : Member::other;
  return member;
}

ClusterStats cluster_stats(std::span<const Member> member, std::span<const double> theta_deg, std::span<const int> z) {
  if (member.size() != theta_deg.size() || member.size() != z.size())
    throw ParameterError("cluster_stats: member, theta_deg and z differ in length");
  ClusterStats s;
  double zc = 0, zo = 0;
  for (std::size_t i = 0; i < member.size(); ++i) {
    if (member[i] == Member::cluster) {
      ++s.n_cluster;
      zc += z[i];
      s.theta_sum_cluster_deg += theta_deg[i];
    } else if (member[i] == Member::other) {
      ++s.n_other;
      zo += z[i];
      s.theta_sum_other_deg += theta_deg[i];
    }
  }
  s.mean_z = mean_or_nan(zc + zo, s.n_cluster + s.n_other);
  s.mean_z_cluster = mean_or_nan(zc, s.n_cluster);
  s.mean_z_other = mean_or_nan(zo, s.n_other);
  s.theta_total_deg = s.theta_sum_cluster_deg + s.theta_sum_other_deg;
  return s;
}

ClusterShape cluster_shape(std::span<const Eigen::Vector3d> points, std::span<const double> masses) {
  if (points.empty()) throw ParameterError("cluster_shape: no points");
  if (!masses.empty() && masses.size() != points.size())
    throw ParameterError("cluster_shape: masses and points differ in length");
  auto mass = [&](std::size_t j) { return masses.empty() ? 1.0 : masses[j]; };
  double m_total = 0;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (std::size_t j = 0; j < points.size(); ++j) {
    if (!(mass(j) > 0)) throw ParameterError("cluster_shape: masses must be > 0");
    m_total += mass(j);
    c += mass(j) * points[j];
  }
  c /= m_total;
  Eigen::Matrix3d I = Eigen::Matrix3d::Zero();
  for (std::size_t j = 0; j < points.size(); ++j) {
    const Eigen::Vector3d r = points[j] - c;
    I += mass(j) * (r.squaredNorm() * Eigen::Matrix3d::Identity() - r * r.transpose());
  }
  ClusterShape s;
  s.n = points.size();
  s.centre_of_mass = c;
  s.inertia = I;
  descending_axes(I, s.moments, s.axes);
  s.i2_over_i1 = s.moments[0] > 0 ? s.moments[1] / s.moments[0] : kNaN;
  s.i3_over_i1 = s.moments[0] > 0 ? s.moments[2] / s.moments[0] : kNaN;
  return s;
}

std::vector<Eigen::Vector3d> cluster_points(std::span<const Eigen::Vector3d> centres, std::span<const Member> member) {
  if (centres.size() != member.size()) throw ParameterError("cluster_points: centres and member differ in length");
  std::vector<Eigen::Vector3d> out;
  for (std::size_t i = 0; i < centres.size(); ++i)
    if (member[i] == Member::cluster) out.push_back(centres[i]);
  return out;
}

std::vector<ProfileBin> theta_profile(std::span<const double> z, std::span<const double> theta, double plane_z,
                                      double window, std::span<const double> window_centres) {
  if (z.size() != theta.size()) throw ParameterError("theta_profile: z and theta differ in length");
  if (!(window > 0)) throw ParameterError("theta_profile: window must be > 0");
  std::vector<ProfileBin> out;
  out.reserve(window_centres.size());
  for (double zc : window_centres) {
    const double lo = zc - 0.5 * window, hi = zc + 0.5 * window;
    ProfileBin b{zc, 0, 0};
    double sum = 0;
    for (std::size_t i = 0; i < z.size(); ++i) {
      const double h = z[i] - plane_z;
      if (h >= lo && h < hi && !std::isnan(theta[i])) {
        ++b.count;
        sum += theta[i];
      }
    }
    b.mean = mean_or_nan(sum, b.count);
    out.push_back(b);
  }
  return out;
}

std::vector<double> profile_centres(double half_range, double step) {
  if (!(step > 0) || !(half_range >= 0)) throw ParameterError("profile_centres: step must be > 0, half_range >= 0");
  std::vector<double> out;
  const auto n = static_cast<long>(std::floor(2 * half_range / step + 1e-9));
  for (long k = 0; k <= n; ++k) out.push_back(-half_range + static_cast<double>(k) * step);
  return out;
}

Fabric fabric_tensor(std::span<const Eigen::Vector3d> normals) {
  Fabric f;
  for (const Eigen::Vector3d& n : normals) {
    const double l = n.norm();
    if (l == 0) continue;
    const Eigen::Vector3d u = n / l;
    f.tensor += u * u.transpose();
    ++f.n;
  }
  if (f.n == 0) return f;
  f.tensor /= static_cast<double>(f.n);
  f.deviator = f.tensor - Eigen::Matrix3d::Identity() / 3.0;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(f.tensor);
  f.eigenvalues = es.eigenvalues();
  f.axes = es.eigenvectors();
  f.anisotropy = std::sqrt(1.5 * (f.deviator.array() * f.deviator.array()).sum());
  return f;
}

}  // namespace ct
