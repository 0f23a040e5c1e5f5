#include "ct/scan_analyses.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <unordered_map>
#include <utility>

#include "ct/error.hpp"

namespace ct {

void ScanAnalysesParams::validate() const {
  if (cluster_percents.empty()) throw ParameterError("scan analyses: cluster_percents is empty");
  for (double q : cluster_percents)
    if (!(q >= 0 && q <= 100)) throw ParameterError(fmt::format("scan analyses: cluster percent {} not in [0, 100]", q));
  if (!(profile_window_L > 0 && std::isfinite(profile_window_L)))
    throw ParameterError(fmt::format("scan analyses: profile_window_L = {} must be > 0", profile_window_L));
  if (!(profile_step_L > 0 && std::isfinite(profile_step_L)))
    throw ParameterError(fmt::format("scan analyses: profile_step_L = {} must be > 0", profile_step_L));
  if (shear_plane_z_vox && !std::isfinite(*shear_plane_z_vox))
    throw ParameterError("scan analyses: shear_plane_z_vox must be finite");
}

ScanAnalyses scan_analyses(std::span<const ScanParticle> particles, std::span<const Contact> contacts,
                           bool contacts_measured, std::int64_t threshold, double L_vox,
                           const ScanAnalysesParams& params) {
  params.validate();
  if (!(L_vox > 0 && std::isfinite(L_vox))) throw ParameterError(fmt::format("scan analyses: L_vox = {} must be > 0", L_vox));
  const std::size_t n = particles.size();
  ScanAnalyses out;
  std::vector<std::int64_t> ids(n);
  std::unordered_map<std::int64_t, std::size_t> index;
  for (std::size_t i = 0; i < n; ++i) {
    ids[i] = particles[i].id;
    if (!index.emplace(ids[i], i).second)
      throw ParameterError(fmt::format("scan analyses: particle id {} appears twice", ids[i]));
    out.theta_deg.push_back(particles[i].theta_deg);
  }

  // contact numbers at the threshold
  out.contacts_measured = contacts_measured;
  std::vector<Eigen::Vector3d> normals;
  if (contacts_measured) {
    out.z.assign(n, 0);
    out.z_arm_pairs.assign(n, 0);
    out.z_wall.assign(n, 0);
    out.arm_contacts.assign(n, std::array<int, 6>{});
    auto at = [&](std::int64_t id) {
      const auto it = index.find(id);
      if (it == index.end()) throw ParameterError(fmt::format("scan analyses: a contact names particle id {}, not in the scan", id));
      return it->second;
    };
    auto arm = [&](std::size_t i, int a) {
      if (a >= 0 && a < 6) ++out.arm_contacts[i][std::size_t(a)];
    };
    std::set<std::pair<std::size_t, std::size_t>> pairs;  // distinct touching pairs (ordered set: deterministic)
    std::set<std::pair<std::size_t, std::size_t>> sure, possible;  // the same over the undecidable pairs' readings
    for (const Contact& c : contacts) {
      if (is_container(c.id_b) || !c.possible(threshold)) continue;
      const std::size_t a = at(c.id_a), b = at(c.id_b);
      possible.insert({std::min(a, b), std::max(a, b)});
      if (c.sure(threshold)) sure.insert({std::min(a, b), std::max(a, b)});
    }
    out.z_min.assign(n, 0);
    out.z_max.assign(n, 0);
    for (const auto& [a, b] : sure) ++out.z_min[a], ++out.z_min[b];
    for (const auto& [a, b] : possible) ++out.z_max[a], ++out.z_max[b];
    for (const Contact& c : contacts) {
      if (!c.holds(threshold)) continue;
      const std::size_t a = at(c.id_a);
      arm(a, c.arm_a);
      if (is_container(c.id_b)) {  // the tube wall or the floor
        ++out.z_wall[a];
        continue;
      }
      const std::size_t b = at(c.id_b);
      arm(b, c.arm_b);
      ++out.z_arm_pairs[a];
      ++out.z_arm_pairs[b];
      pairs.insert({std::min(a, b), std::max(a, b)});
      normals.push_back(c.normal);
    }
    for (const auto& [a, b] : pairs) {
      ++out.z[a];
      ++out.z[b];
    }
    out.fabric = fabric_tensor(normals);
  }

  // the rigid cluster at each cut
  std::vector<Eigen::Vector3d> centres(n);
  for (std::size_t i = 0; i < n; ++i) centres[i] = particles[i].centre_vox;
  const std::vector<int> zero(n, 0);
  for (double q : params.cluster_percents) {
    ClusterAtCut cut;
    cut.q_percent = q;
    cut.member = select_rigid_cluster(ids, out.theta_deg, q);
    cut.stats = cluster_stats(cut.member, out.theta_deg, contacts_measured ? std::span<const int>(out.z) : zero);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    cut.mean_z_range = cut.mean_z_cluster_range = cut.mean_z_other_range = {nan, nan};
    if (!contacts_measured) {
      cut.stats.mean_z = cut.stats.mean_z_cluster = cut.stats.mean_z_other = nan;
    } else {
      const ClusterStats lo = cluster_stats(cut.member, out.theta_deg, out.z_min);
      const ClusterStats hi = cluster_stats(cut.member, out.theta_deg, out.z_max);
      cut.mean_z_range = {lo.mean_z, hi.mean_z};
      cut.mean_z_cluster_range = {lo.mean_z_cluster, hi.mean_z_cluster};
      cut.mean_z_other_range = {lo.mean_z_other, hi.mean_z_other};
    }
    const std::vector<Eigen::Vector3d> pts = cluster_points(centres, cut.member);
    if (!pts.empty()) cut.shape = cluster_shape(pts);
    out.clusters.push_back(std::move(cut));
  }

  // ⟨θ_i⟩(z)
  std::vector<double> z(n);
  double zmin = std::numeric_limits<double>::infinity(), zmax = -zmin;
  for (std::size_t i = 0; i < n; ++i) {
    z[i] = particles[i].centre_vox.z();
    zmin = std::min(zmin, z[i]);
    zmax = std::max(zmax, z[i]);
  }
  out.shear_plane_z_vox = params.shear_plane_z_vox ? *params.shear_plane_z_vox : n ? 0.5 * (zmin + zmax) : 0.0;
  out.profile_window_vox = params.profile_window_L * L_vox;
  if (n) {
    const double step = params.profile_step_L * L_vox;
    const double reach = std::max(std::abs(zmax - out.shear_plane_z_vox), std::abs(zmin - out.shear_plane_z_vox));
    const double half = std::ceil(reach / step) * step;
    const std::vector<double> cs = profile_centres(half, step);
    out.profile = theta_profile(z, out.theta_deg, out.shear_plane_z_vox, out.profile_window_vox, cs);
  }
  return out;
}

namespace {
std::string fixed6(double v) { return std::isfinite(v) ? fmt::format("{:.6f}", v) : std::string(); }
nlohmann::json jnum(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }
}  // namespace

std::string clusters_csv(std::span<const ScanParticle> particles, const ScanAnalyses& a) {
  std::string s = "id,theta_deg,z,z_arm_pairs,z_wall";
  for (int k = 0; k < 6; ++k) s += fmt::format(",arm_contacts_{}", k);
  for (const ClusterAtCut& c : a.clusters) s += fmt::format(",c{:g}", c.q_percent);
  s += '\n';
  for (std::size_t i = 0; i < particles.size(); ++i) {
    s += fmt::format("{},{}", particles[i].id, fixed6(a.theta_deg[i]));
    if (a.contacts_measured) {
      s += fmt::format(",{},{},{}", a.z[i], a.z_arm_pairs[i], a.z_wall[i]);
      for (int k : a.arm_contacts[i]) s += fmt::format(",{}", k);
    } else {
      s += std::string(9, ',');
    }
    for (const ClusterAtCut& c : a.clusters)
      s += c.member[i] == Member::cluster ? ",1" : c.member[i] == Member::other ? ",0" : ",";
    s += '\n';
  }
  return s;
}

std::string profile_csv(const ScanAnalyses& a) {
  std::string s = "z_rel_vox,z_vox,count,mean_theta_deg\n";
  for (const ProfileBin& b : a.profile)
    s += fmt::format("{:.4f},{:.4f},{},{}\n", b.z_centre, b.z_centre + a.shear_plane_z_vox, b.count, fixed6(b.mean));
  return s;
}

nlohmann::json scan_analyses_json(const ScanAnalyses& a) {
  auto vec = [](const Eigen::Vector3d& v) { return nlohmann::json{jnum(v.x()), jnum(v.y()), jnum(v.z())}; };
  auto mat = [&](const Eigen::Matrix3d& m) {  // rows
    nlohmann::json r = nlohmann::json::array();
    for (int i = 0; i < 3; ++i) r.push_back(vec(m.row(i).transpose()));
    return r;
  };
  auto cols = [&](const Eigen::Matrix3d& m) {  // the columns, each a unit axis
    nlohmann::json r = nlohmann::json::array();
    for (int k = 0; k < 3; ++k) r.push_back(vec(m.col(k)));
    return r;
  };
  nlohmann::json j;
  j["theta"] = "theta_sum (sum of |bend| over the 12 pairs; no reference scan)";
  nlohmann::json cl = nlohmann::json::array();
  for (const ClusterAtCut& c : a.clusters) {
    const ClusterStats& s = c.stats;
    nlohmann::json e = {{"q_percent", c.q_percent},
                        {"n_cluster", s.n_cluster},
                        {"n_other", s.n_other},
                        {"mean_z", jnum(s.mean_z)},
                        {"mean_z_cluster", jnum(s.mean_z_cluster)},
                        {"mean_z_other", jnum(s.mean_z_other)},
                        {"mean_z_range", {jnum(c.mean_z_range[0]), jnum(c.mean_z_range[1])}},
                        {"mean_z_cluster_range", {jnum(c.mean_z_cluster_range[0]), jnum(c.mean_z_cluster_range[1])}},
                        {"mean_z_other_range", {jnum(c.mean_z_other_range[0]), jnum(c.mean_z_other_range[1])}},
                        {"theta_sum_cluster_deg", jnum(s.theta_sum_cluster_deg)},
                        {"theta_sum_other_deg", jnum(s.theta_sum_other_deg)},
                        {"theta_total_deg", jnum(s.theta_total_deg)}};
    if (c.shape)
      e["shape"] = {{"n", c.shape->n},
                    {"centre_of_mass_vox", vec(c.shape->centre_of_mass)},
                    {"moments_vox2", vec(c.shape->moments)},
                    {"i2_over_i1", jnum(c.shape->i2_over_i1)},
                    {"i3_over_i1", jnum(c.shape->i3_over_i1)},
                    {"axes", cols(c.shape->axes)}};
    cl.push_back(e);
  }
  j["clusters"] = cl;
  j["profile"] = {{"shear_plane_z_vox", a.shear_plane_z_vox}, {"window_vox", a.profile_window_vox}, {"bins", a.profile.size()}};
  if (a.fabric)
    j["fabric"] = {{"n", a.fabric->n},
                   {"tensor", mat(a.fabric->tensor)},
                   {"eigenvalues", vec(a.fabric->eigenvalues)},
                   {"axes", cols(a.fabric->axes)},
                   {"anisotropy", jnum(a.fabric->anisotropy)}};
  return j;
}

}  // namespace ct
