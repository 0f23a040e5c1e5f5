#include "ct/series.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <set>
#include <unordered_map>

#include "ct/error.hpp"
#include "ct/rigid_cluster.hpp"
#include "ct/tables.hpp"

namespace ct {

namespace {

// Minimum-cost perfect assignment on a square matrix (row-major, n × n): the Hungarian algorithm with potentials
// (Kuhn–Munkres as in Jonker–Volgenant's shortest augmenting paths), O(n³). Returns the column of each row.
std::vector<int> hungarian(const std::vector<double>& cost, int n) {
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<double> u(std::size_t(n) + 1, 0), v(std::size_t(n) + 1, 0), minv(std::size_t(n) + 1);
  std::vector<int> p(std::size_t(n) + 1, 0), way(std::size_t(n) + 1, 0);
  std::vector<char> used(std::size_t(n) + 1);
  for (int i = 1; i <= n; ++i) {
    p[0] = i;
    int j0 = 0;
    std::fill(minv.begin(), minv.end(), inf);
    std::fill(used.begin(), used.end(), 0);
    do {
      used[std::size_t(j0)] = 1;
      const int i0 = p[std::size_t(j0)];
      double delta = inf;
      int j1 = 0;
      for (int j = 1; j <= n; ++j)
        if (!used[std::size_t(j)]) {
          const double cur = cost[std::size_t(i0 - 1) * std::size_t(n) + std::size_t(j - 1)] - u[std::size_t(i0)] -
                             v[std::size_t(j)];
          if (cur < minv[std::size_t(j)]) minv[std::size_t(j)] = cur, way[std::size_t(j)] = j0;
          if (minv[std::size_t(j)] < delta) delta = minv[std::size_t(j)], j1 = j;
        }
      for (int j = 0; j <= n; ++j)
        if (used[std::size_t(j)]) {
          u[std::size_t(p[std::size_t(j)])] += delta;
          v[std::size_t(j)] -= delta;
        } else {
          minv[std::size_t(j)] -= delta;
        }
      j0 = j1;
    } while (p[std::size_t(j0)] != 0);
    do {
      const int j1 = way[std::size_t(j0)];
      p[std::size_t(j0)] = p[std::size_t(j1)];
      j0 = j1;
    } while (j0);
  }
  std::vector<int> col(std::size_t(n), -1);
  for (int j = 1; j <= n; ++j)
    if (p[std::size_t(j)] > 0) col[std::size_t(p[std::size_t(j)] - 1)] = j - 1;
  return col;
}

}  // namespace

Tracking track_particles(std::span<const FoundParticle> earlier, std::span<const FoundParticle> later,
                         double max_move_vox) {
  if (!(max_move_vox > 0 && std::isfinite(max_move_vox)))
    throw ParameterError(fmt::format("tracking: max_move_vox = {} must be > 0", max_move_vox));
  const int np = int(earlier.size()), nn = int(later.size()), n = np + nn;
  Tracking t;
  t.next_of_prev.assign(std::size_t(np), -1);
  t.prev_of_next.assign(std::size_t(nn), -1);
  if (np == 0 || nn == 0) return t;
  // rows: earlier particles, then one "new" row per later particle; columns: later particles, then one "lost"
  // column per earlier particle. Leaving a pair unmatched costs max/2 + max/2; a pair beyond max is forbidden.
  const double half = 0.5 * max_move_vox, forbidden = 1e6 * max_move_vox * (1 + n);
  std::vector<double> cost(std::size_t(n) * std::size_t(n), 0.0);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      double c = 0;
      if (i < np && j < nn) {
        const double d = (earlier[std::size_t(i)].centre_vox - later[std::size_t(j)].centre_vox).norm();
        c = d < max_move_vox ? d : forbidden;
      } else if (i < np || j < nn) {
        c = (i < np && j == nn + i) || (j < nn && i == np + j) ? half : forbidden;
      }
      cost[std::size_t(i) * std::size_t(n) + std::size_t(j)] = c;
    }
  const std::vector<int> col = hungarian(cost, n);
  for (int i = 0; i < np; ++i) {
    const int j = col[std::size_t(i)];
    if (j >= 0 && j < nn) {
      const double d = (earlier[std::size_t(i)].centre_vox - later[std::size_t(j)].centre_vox).norm();
      if (d < max_move_vox) {
        t.next_of_prev[std::size_t(i)] = j;
        t.prev_of_next[std::size_t(j)] = i;
        t.total_move_vox += d;
      }
    }
  }
  return t;
}

Series series_analysis(std::span<const SeriesScan> scans, double max_move_vox, double L_vox,
                       const ScanAnalysesParams& params_in) {
  if (scans.empty()) throw ParameterError("series: no scan");
  params_in.validate();
  Series out;
  // the reference: the first scan's bends by particle id
  std::vector<ParticleBends> reference;
  for (const FoundParticle& f : scans[0].particles)
    if (f.bend_deg) reference.push_back({f.id, *f.bend_deg});
  std::int64_t next_track = 0;
  for (const FoundParticle& f : scans[0].particles) next_track = std::max(next_track, f.id + 1);
  ScanAnalysesParams params = params_in;
  std::set<std::int64_t> previous_cluster;
  for (std::size_t k = 0; k < scans.size(); ++k) {
    const SeriesScan& sc = scans[k];
    SeriesStep st;
    st.track.assign(sc.particles.size(), -1);
    if (k == 0) {
      for (std::size_t i = 0; i < sc.particles.size(); ++i) st.track[i] = sc.particles[i].id;
      st.matched = sc.particles.size();
    } else {
      const Tracking tr = track_particles(scans[k - 1].particles, sc.particles, max_move_vox);
      const std::vector<std::int64_t>& prev = out.steps.back().track;
      for (std::size_t j = 0; j < sc.particles.size(); ++j) {
        const int i = tr.prev_of_next[j];
        if (i >= 0) {
          st.track[j] = prev[std::size_t(i)];
          ++st.matched;
        } else {
          st.track[j] = next_track++;
          ++st.appeared;
        }
      }
      st.lost = scans[k - 1].particles.size() - st.matched;
    }
    // θ_i against the first scan, by track id
    std::vector<ParticleBends> now;
    std::vector<std::size_t> with_bends;
    for (std::size_t i = 0; i < sc.particles.size(); ++i)
      if (sc.particles[i].bend_deg) {
        now.push_back({st.track[i], *sc.particles[i].bend_deg});
        with_bends.push_back(i);
      }
    const std::vector<double> th = theta_against_reference_deg(now, reference);
    std::vector<ScanParticle> sp(sc.particles.size());
    for (std::size_t i = 0; i < sc.particles.size(); ++i)
      sp[i] = {st.track[i], sc.particles[i].centre_vox, std::numeric_limits<double>::quiet_NaN()};
    for (std::size_t m = 0; m < with_bends.size(); ++m) sp[with_bends[m]].theta_deg = th[m];
    // contacts with track ids
    std::unordered_map<std::int64_t, std::int64_t> track_of;
    for (std::size_t i = 0; i < sc.particles.size(); ++i) track_of[sc.particles[i].id] = st.track[i];
    std::vector<Contact> cs;
    if (sc.contacts)
      for (const FoundContact& f : *sc.contacts) {
        Contact c;
        const auto ia = track_of.find(f.id_a);
        const auto ib = track_of.find(f.id_b);
        if (ia == track_of.end() || (!is_container(f.id_b) && ib == track_of.end()))
          throw InputError(fmt::format("series: scan '{}' has a contact naming particle {} or {}, not in its particles",
                                       sc.name, f.id_a, f.id_b));
        c.id_a = ia->second;
        c.id_b = is_container(f.id_b) ? f.id_b : ib->second;
        c.arm_a = f.arm_a;
        c.arm_b = f.arm_b;
        c.point_vox = f.point_vox;
        c.normal = f.normal;
        c.level = c.image_level = 1;  // holds at threshold 0 (the file's contacts are those that hold)
        c.gap_vox = f.gap_vox;        // NaN σ (a file without the column): never undecidable
        c.gap_sd_vox = f.gap_sd_vox;
        cs.push_back(c);
      }
    st.analyses = scan_analyses(sp, cs, sc.contacts.has_value(), 0, L_vox, params);
    if (k == 0 && !params.shear_plane_z_vox) params.shear_plane_z_vox = st.analyses.shear_plane_z_vox;
    st.theta_total_deg = 0;
    for (const ScanParticle& p : sp)
      if (std::isfinite(p.theta_deg)) st.theta_total_deg += p.theta_deg;
    std::set<std::int64_t> cluster;
    const ClusterAtCut& c0 = st.analyses.clusters.front();
    for (std::size_t i = 0; i < sp.size(); ++i)
      if (c0.member[i] == Member::cluster) cluster.insert(sp[i].id);
    if (k == 0 || cluster.empty()) {
      st.cluster_changed = std::numeric_limits<double>::quiet_NaN();
    } else {
      std::size_t changed = 0;
      for (std::int64_t id : cluster) changed += previous_cluster.count(id) == 0;
      st.cluster_changed = double(changed) / double(cluster.size());
    }
    previous_cluster = std::move(cluster);
    out.steps.push_back(std::move(st));
  }
  return out;
}

namespace {
std::string csv6(double v) { return std::isfinite(v) ? fmt::format("{:.6g}", v) : std::string(); }
}  // namespace

std::string series_csv(std::span<const SeriesScan> scans, const Series& s) {
  std::string h = "step,name,strain,particles,matched,lost,new,theta_total_deg,mean_z";
  if (!s.steps.empty())
    for (const ClusterAtCut& c : s.steps[0].analyses.clusters)
      h += fmt::format(",n_c{0:g},mean_z_c{0:g},mean_z_o{0:g},i2_over_i1_c{0:g},i3_over_i1_c{0:g}", c.q_percent);
  h += ",cluster_changed,mean_z_min,mean_z_max";
  if (!s.steps.empty())
    for (const ClusterAtCut& c : s.steps[0].analyses.clusters)
      h += fmt::format(",mean_z_c{0:g}_min,mean_z_c{0:g}_max,mean_z_o{0:g}_min,mean_z_o{0:g}_max", c.q_percent);
  h += "\n";
  std::string out = h;
  for (std::size_t k = 0; k < s.steps.size(); ++k) {
    const SeriesStep& st = s.steps[k];
    const ClusterStats& c0 = st.analyses.clusters.front().stats;
    out += fmt::format("{},{},{},{},{},{},{},{},{}", k, scans[k].name, csv6(scans[k].strain), st.track.size(), st.matched,
                       st.lost, st.appeared, csv6(st.theta_total_deg), csv6(c0.mean_z));
    for (const ClusterAtCut& c : st.analyses.clusters) {
      const double i2 = c.shape ? c.shape->i2_over_i1 : std::numeric_limits<double>::quiet_NaN();
      const double i3 = c.shape ? c.shape->i3_over_i1 : std::numeric_limits<double>::quiet_NaN();
      out += fmt::format(",{},{},{},{},{}", c.stats.n_cluster, csv6(c.stats.mean_z_cluster), csv6(c.stats.mean_z_other),
                         csv6(i2), csv6(i3));
    }
    const ClusterAtCut& k0 = st.analyses.clusters.front();
    out += fmt::format(",{},{},{}", csv6(st.cluster_changed), csv6(k0.mean_z_range[0]), csv6(k0.mean_z_range[1]));
    for (const ClusterAtCut& c : st.analyses.clusters)
      out += fmt::format(",{},{},{},{}", csv6(c.mean_z_cluster_range[0]), csv6(c.mean_z_cluster_range[1]),
                         csv6(c.mean_z_other_range[0]), csv6(c.mean_z_other_range[1]));
    out += "\n";
  }
  return out;
}

std::string tracks_csv(std::span<const SeriesScan> scans, const Series& s) {
  std::string out = "step,id,track,theta_deg,in_cluster\n";
  for (std::size_t k = 0; k < s.steps.size(); ++k) {
    const SeriesStep& st = s.steps[k];
    const auto& m = st.analyses.clusters.front().member;
    for (std::size_t i = 0; i < st.track.size(); ++i)
      out += fmt::format("{},{},{},{},{}\n", k, scans[k].particles[i].id, st.track[i], csv6(st.analyses.theta_deg[i]),
                         m[i] == Member::cluster ? "1" : m[i] == Member::other ? "0" : "");
  }
  return out;
}

std::string profiles_csv(std::span<const SeriesScan> scans, const Series& s) {
  std::string out = "step,strain,z_rel_vox,count,mean_theta_deg\n";
  for (std::size_t k = 0; k < s.steps.size(); ++k)
    for (const ProfileBin& b : s.steps[k].analyses.profile)
      out += fmt::format("{},{},{:.4f},{},{}\n", k, csv6(scans[k].strain), b.z_centre, b.count, csv6(b.mean));
  return out;
}

AnalysisGeometry read_analysis_geometry(const std::filesystem::path& rj) {
  std::ifstream f(rj);
  if (!f) throw InputError(fmt::format("{}: cannot open (not a ct analyze output?)", rj.string()));
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const std::exception& e) {
    throw InputError(fmt::format("{}: not JSON ({})", rj.string(), e.what()));
  }
  const auto at = [&](const char* section, const char* name) -> const nlohmann::json& {
    if (!j.is_object() || !j.contains(section) || !j[section].is_object() || !j[section].contains(name))
      throw InputError(fmt::format("{}: no key '{}.{}' (not a ct analyze report?)", rj.string(), section, name));
    return j[section][name];
  };
  const auto positive = [&](const nlohmann::json& v, const std::string& what) {
    if (!v.is_number() || !(v.get<double>() > 0) || !std::isfinite(v.get<double>()))
      throw InputError(fmt::format("{}: '{}' must be a number > 0, found {}", rj.string(), what, v.dump()));
    return v.get<double>();
  };
  AnalysisGeometry g;
  g.d_mm = positive(at("parameters", "d_mm"), "parameters.d_mm");
  g.L_mm = positive(at("parameters", "L_mm"), "parameters.L_mm");
  const nlohmann::json& vz = at("input", "voxel_mm_zyx");
  const nlohmann::json& sz = at("input", "shape_zyx");
  if (!vz.is_array() || vz.size() != 3)
    throw InputError(fmt::format("{}: 'input.voxel_mm_zyx' is not 3 numbers: {}", rj.string(), vz.dump()));
  if (!sz.is_array() || sz.size() != 3 ||
      !std::all_of(sz.begin(), sz.end(), [](const auto& v) { return v.is_number_integer() && v.template get<std::int64_t>() >= 1; }))
    throw InputError(fmt::format("{}: 'input.shape_zyx' is not 3 integers ≥ 1: {}", rj.string(), sz.dump()));
  for (int a = 0; a < 3; ++a) g.voxel_mm_zyx[a] = positive(vz[std::size_t(a)], "input.voxel_mm_zyx");
  g.shape = Shape{sz[0].get<index_t>(), sz[1].get<index_t>(), sz[2].get<index_t>()};
  return g;
}

SeriesInput read_series_scans(std::span<const std::filesystem::path> dirs, std::span<const double> strain) {
  if (!strain.empty() && strain.size() != dirs.size())
    throw ParameterError(fmt::format("--strain has {} values for {} scans", strain.size(), dirs.size()));
  SeriesInput in;
  for (std::size_t k = 0; k < dirs.size(); ++k) {
    const std::filesystem::path& dir = dirs[k];
    const std::filesystem::path rj = dir / "report.json";
    const AnalysisGeometry g = read_analysis_geometry(rj);
    const double d = g.d_mm, L = g.L_mm, vox = g.voxel_mm_zyx[2];
    const std::string key = fmt::format("d = {} mm, L = {} mm, voxel {} mm, volume [{},{},{}]", d, L, vox, g.shape.nz,
                                        g.shape.ny, g.shape.nx);
    if (k == 0) {
      in.geometry = key;
      in.d_vox = d / vox;
      in.L_vox = L / vox;
    } else if (key != in.geometry) {
      throw InputError(
          fmt::format("{}: the scans differ ({} against the first scan's {})", dir.string(), key, in.geometry));
    }
    SeriesScan s;
    s.name = dir.filename().empty() ? dir.parent_path().filename().string() : dir.filename().string();
    s.strain = strain.empty() ? double(k) : strain[k];
    s.particles = read_found_particles(dir / "particles.csv");
    if (std::filesystem::exists(dir / "contacts.csv")) s.contacts = read_found_contacts(dir / "contacts.csv");
    in.scans.push_back(std::move(s));
  }
  return in;
}

void write_series_tables(const std::filesystem::path& dir, std::span<const SeriesScan> scans, const Series& s) {
  write_text_file(dir / "series.csv", series_csv(scans, s));
  write_text_file(dir / "tracks.csv", tracks_csv(scans, s));
  write_text_file(dir / "profiles.csv", profiles_csv(scans, s));
}

}  // namespace ct
