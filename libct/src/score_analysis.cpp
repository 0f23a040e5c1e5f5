#include "ct/score_analysis.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>
#include <unordered_map>

#include "ct/error.hpp"
#include "ct/pose.hpp"

namespace ct {

AnalysisScore score_analysis(const synth::Scene& scene, const synth::Truth& truth,
                             std::span<const FoundParticle> found, const std::vector<FoundContact>* contacts,
                             bool floor_measured) {
  if (scene.shapes.empty()) throw ParameterError("score: the scene has no shape");
  AnalysisScore s;
  const StarShape& shape = scene.shapes.front();
  s.spheres = shape.is_sphere();
  s.n_true = truth.particles.size();
  s.n_found = found.size();
  std::vector<Eigen::Vector3d> tc, fc;
  for (const auto& t : truth.particles) tc.push_back(t.centre_vox);
  for (const auto& f : found) fc.push_back(f.centre_vox);
  const CentreMatch m = match_centres(tc, fc, 0.5 * shape.d_mm / scene.volume.voxel_mm);
  s.matched = m.pairs.size();
  s.missed = m.missed.size();
  s.spurious = m.spurious.size();
  std::vector<double> ce, oe, be, se;
  std::unordered_map<std::int64_t, std::int64_t> to_truth;  // found id → truth id
  for (std::size_t k = 0; k < m.pairs.size(); ++k) {
    const auto [ti, fi] = m.pairs[k];
    const synth::ParticleTruth& t = truth.particles[std::size_t(ti)];
    const FoundParticle& f = found[std::size_t(fi)];
    to_truth[f.id] = t.id;
    if (f.flags.find("truncated_border") != std::string::npos) {
      ++s.fragments;
      continue;
    }
    ce.push_back(m.error[k]);
    s.min_overlap = std::min(s.min_overlap, f.overlap);
    if (std::isfinite(f.d_vox)) se.push_back(std::abs(f.d_vox - t.d_mm / scene.volume.voxel_mm));
    if (s.spheres) continue;
    oe.push_back(orientation_error_deg(f.R, t.R));
    if (f.bend_deg) {
      const auto b = bends_in_true_order(*f.bend_deg, hexapod_arm_map(f.R, t.R));
      for (int q = 0; q < 12; ++q) be.push_back(std::abs(b[std::size_t(q)] - t.bend_deg[std::size_t(q)]));
    }
  }
  s.centre_vox = percentiles(ce);
  s.orientation_deg = percentiles(oe);
  s.bend_deg = percentiles(be);
  s.n_bends = be.size();
  s.size_d_vox = percentiles(se);
  s.n_sizes = se.size();
  if (!contacts) return s;

  using Key = std::pair<std::int64_t, std::int64_t>;
  auto key = [](std::int64_t a, std::int64_t b) {
    return b < 0 ? Key{a, b} : Key{std::min(a, b), std::max(a, b)};
  };
  std::map<Key, double> gap;  // truth pair → smallest gap
  for (const auto& c : truth.pairs) {
    if (c.b == synth::kFloorId && !floor_measured) continue;
    const Key k = key(c.a, c.b);
    const auto it = gap.find(k);
    gap[k] = it == gap.end() ? c.gap_vox : std::min(it->second, c.gap_vox);
  }
  std::set<Key> called;
  std::int64_t unknown = std::numeric_limits<std::int64_t>::min();  // unmatched particles: keys of their own
  auto truth_id = [&](std::int64_t id) {
    const auto it = to_truth.find(id);
    return it == to_truth.end() ? unknown++ : it->second;
  };
  for (const FoundContact& c : *contacts) {
    if (c.id_b == kContactFloor && !floor_measured) continue;
    const std::int64_t a = truth_id(c.id_a);
    called.insert(c.id_b == kContactWall    ? Key{a, synth::kWallId}
                  : c.id_b == kContactFloor ? Key{a, synth::kFloorId}
                                            : key(a, truth_id(c.id_b)));
  }
  // P / R / F1 over the pairs `in` selects
  auto score_pairs = [&](auto&& in) {
    ContactScore cs;
    int tp_t = 0, fp_t = 0, fn_t = 0;
    for (const auto& [k, g] : gap) {
      if (!in(k)) continue;
      const bool is_contact = g <= 0, was_called = called.count(k) > 0;
      cs.true_contacts += is_contact;
      cs.tp += is_contact && was_called;
      cs.fn += is_contact && !was_called;
      if (g > 0 && g < 1) {
        ++cs.near_misses;
        cs.called_near_misses += was_called;
      }
      // the targets' truth: a contact at gap ≤ kTargetContactGap, none at ≥ kTargetApartGap, between: not scored
      const bool target_contact = g <= kTargetContactGap, target_apart = g >= kTargetApartGap;
      tp_t += target_contact && was_called;
      fn_t += target_contact && !was_called;
      fp_t += target_apart && was_called;
    }
    for (const Key& k : called) {
      if (!in(k)) continue;
      ++cs.called;
      const auto it = gap.find(k);
      cs.false_far += it == gap.end() || it->second >= 1.0;
      fp_t += it == gap.end();  // a call where the truth has no near pair at all
    }
    cs.fp = cs.called - cs.tp;
    auto f1 = [](int tp, int fp, int fn) { return 2 * tp + fp + fn > 0 ? 2.0 * tp / (2 * tp + fp + fn) : 1.0; };
    cs.precision = cs.called ? double(cs.tp) / cs.called : 1.0;
    cs.recall = cs.true_contacts ? double(cs.tp) / cs.true_contacts : 1.0;
    cs.f1 = f1(cs.tp, cs.fp, cs.fn);
    cs.f1_resolved = f1(cs.tp, cs.fp - cs.called_near_misses, cs.fn);
    cs.precision_target = tp_t + fp_t ? double(tp_t) / (tp_t + fp_t) : 1.0;
    cs.recall_target = tp_t + fn_t ? double(tp_t) / (tp_t + fn_t) : 1.0;
    cs.f1_target = f1(tp_t, fp_t, fn_t);
    return cs;
  };
  s.contacts = score_pairs([](const Key&) { return true; });
  if (floor_measured) s.floor_contacts = score_pairs([](const Key& k) { return k.second == synth::kFloorId; });
  return s;
}

std::vector<FoundParticle> found_particles(const Analysis& a) {
  std::vector<FoundParticle> out;
  for (const ParticleResult& r : a.particles) {
    FoundParticle f;
    f.id = r.id;
    f.centre_vox = r.pose.centre_vox;
    f.R = r.pose.R;
    if (r.bends) f.bend_deg = r.bends->bend_deg;
    f.overlap = r.overlap;
    f.flags = r.flags;
    if (r.radius_vox > 0) f.d_vox = 2 * r.radius_vox;
    else if (r.size.fitted) f.d_vox = r.size.d_mm / a.segmentation.input.spacing.x_mm;
    out.push_back(std::move(f));
  }
  return out;
}

std::optional<std::vector<FoundContact>> found_contacts(const Analysis& a) {
  if (!a.contacts) return std::nullopt;
  std::vector<FoundContact> out;
  for (const Contact* c : a.contacts->holding()) out.push_back({c->id_a, c->id_b, c->point_vox, c->arm_a, c->arm_b, c->normal});
  return out;
}

namespace {

// A CSV of our own tables: a header row, comma-separated cells (no quoting: the tables hold none), columns by name.
struct Csv {
  std::filesystem::path path;
  std::vector<std::string> header;
  std::vector<std::vector<std::string>> rows;
  std::size_t col(const std::string& name) const {
    const auto it = std::find(header.begin(), header.end(), name);
    if (it == header.end()) throw InputError(fmt::format("{}: no column '{}'", path.string(), name));
    return std::size_t(it - header.begin());
  }
  double num(std::size_t r, std::size_t c) const {
    const std::string& v = rows[r].at(c);
    std::size_t used = 0;
    double x = std::numeric_limits<double>::quiet_NaN();
    try {
      x = std::stod(v, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used == 0 || used != v.size() || !std::isfinite(x))
      throw InputError(fmt::format("{}: line {}: column '{}' holds '{}', not a finite number", path.string(), r + 2,
                                   header[c], v));
    return x;
  }
};

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> cells;
  std::string cell;
  for (char ch : line) {
    if (ch == ',') {
      cells.push_back(cell);
      cell.clear();
    } else if (ch != '\r') {
      cell += ch;
    }
  }
  cells.push_back(cell);
  return cells;
}

Csv read_csv(const std::filesystem::path& p) {
  std::ifstream in(p);
  if (!in) throw InputError(fmt::format("{}: cannot open", p.string()));
  Csv c;
  c.path = p;
  std::string line;
  if (!std::getline(in, line)) throw InputError(fmt::format("{}: empty (no header)", p.string()));
  c.header = split(line);
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    auto cells = split(line);
    if (cells.size() != c.header.size())
      throw InputError(fmt::format("{}: line {} has {} cells, the header {}", p.string(), c.rows.size() + 2,
                                   cells.size(), c.header.size()));
    c.rows.push_back(std::move(cells));
  }
  return c;
}

}  // namespace

std::vector<FoundParticle> read_found_particles(const std::filesystem::path& path) {
  const Csv c = read_csv(path);
  const std::size_t id = c.col("id"), x = c.col("x"), y = c.col("y"), z = c.col("z"), ov = c.col("overlap"),
                    fl = c.col("flags");
  std::array<std::size_t, 9> rc{};
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) rc[std::size_t(3 * i + j)] = c.col(fmt::format("r{}{}", i, j));
  std::array<std::size_t, 12> bc{};
  for (int q = 0; q < 12; ++q) bc[std::size_t(q)] = c.col(fmt::format("bend_{}", q));
  // optional columns: a sphere's radius, a hexapod's fitted d (files written before them, or truth files, lack them)
  constexpr std::size_t npos = std::size_t(-1);
  auto optional_col = [&](const char* name) {
    const auto it = std::find(c.header.begin(), c.header.end(), name);
    return it == c.header.end() ? npos : std::size_t(it - c.header.begin());
  };
  const std::size_t rad = optional_col("radius_vox"), dv = optional_col("d_vox");
  std::vector<FoundParticle> out;
  for (std::size_t r = 0; r < c.rows.size(); ++r) {
    FoundParticle f;
    f.id = std::int64_t(c.num(r, id));
    f.centre_vox = {c.num(r, x), c.num(r, y), c.num(r, z)};
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) f.R(i, j) = c.num(r, rc[std::size_t(3 * i + j)]);
    f.overlap = c.num(r, ov);
    f.flags = c.rows[r][fl];
    if (rad != npos && !c.rows[r][rad].empty() && c.num(r, rad) > 0) f.d_vox = 2 * c.num(r, rad);
    else if (dv != npos && !c.rows[r][dv].empty()) f.d_vox = c.num(r, dv);
    if (!c.rows[r][bc[0]].empty()) {
      std::array<double, 12> b{};
      for (int q = 0; q < 12; ++q) b[std::size_t(q)] = c.num(r, bc[std::size_t(q)]);
      f.bend_deg = b;
    }
    out.push_back(std::move(f));
  }
  return out;
}

std::vector<FoundContact> read_found_contacts(const std::filesystem::path& path) {
  const Csv c = read_csv(path);
  const std::size_t a = c.col("id_a"), b = c.col("id_b"), x = c.col("x"), y = c.col("y"), z = c.col("z"),
                    nx = c.col("nx"), ny = c.col("ny"), nz = c.col("nz"), aa = c.col("arm_a"), ab = c.col("arm_b");
  // optional columns (files written before them have neither)
  constexpr std::size_t npos = std::size_t(-1);
  auto optional_col = [&](const char* name) {
    const auto it = std::find(c.header.begin(), c.header.end(), name);
    return it == c.header.end() ? npos : std::size_t(it - c.header.begin());
  };
  const std::size_t gv = optional_col("gap_vox"), gs = optional_col("gap_sd_vox");
  std::vector<FoundContact> out;
  for (std::size_t r = 0; r < c.rows.size(); ++r) {
    FoundContact k;
    k.id_a = std::int64_t(c.num(r, a));
    k.id_b = c.rows[r][b] == "wall"    ? kContactWall
             : c.rows[r][b] == "floor" ? kContactFloor
                                       : std::int64_t(c.num(r, b));
    k.point_vox = {c.num(r, x), c.num(r, y), c.num(r, z)};
    k.normal = {c.num(r, nx), c.num(r, ny), c.num(r, nz)};
    k.arm_a = int(c.num(r, aa));
    k.arm_b = int(c.num(r, ab));
    // "nan" or empty: not measured
    auto maybe = [&](std::size_t col) {
      const std::string& v = c.rows[r].at(col);
      return v.empty() || v == "nan" ? std::numeric_limits<double>::quiet_NaN() : c.num(r, col);
    };
    if (gv != npos) k.gap_vox = maybe(gv);
    if (gs != npos) k.gap_sd_vox = maybe(gs);
    out.push_back(k);
  }
  return out;
}

std::string score_table(const AnalysisScore& s) {
  auto row = [](const char* what, const Percentiles& p, const char* unit, double t_med, double t_p95) {
    return fmt::format("{:<14} median {:>8.4f}  p95 {:>8.4f}  max {:>8.4f} {:<4}  target ≤ {} / {}{}\n", what,
                       p.median, p.p95, p.max, unit, t_med, t_p95,
                       p.median <= t_med && p.p95 <= t_p95 ? "  met" : "  NOT MET");
  };
  std::string t = fmt::format("particles      true {}  found {}  matched {}  missed {}  false {}{}{}\n", s.n_true,
                              s.n_found, s.matched, s.missed, s.spurious,
                              s.fragments ? fmt::format("  ({} border fragments not scored)", s.fragments) : "",
                              s.missed == 0 && s.spurious == 0 ? "  met" : "  NOT MET");
  t += row("centre", s.centre_vox, "vox", 0.2, 0.5);
  if (!s.spheres) {
    t += row("orientation", s.orientation_deg, "deg", 0.1, 0.3);
    if (s.n_bends) t += row("bend angles", s.bend_deg, "deg", 0.15, 0.4);
    t += fmt::format("min overlap    {:.4f}\n", s.min_overlap);
  }
  if (s.n_sizes)
    t += fmt::format("size d         median {:>8.4f}  p95 {:>8.4f}  max {:>8.4f} vox   ({} particles' fitted d)\n",
                     s.size_d_vox.median, s.size_d_vox.p95, s.size_d_vox.max, s.n_sizes);
  if (s.contacts) {
    const ContactScore& c = *s.contacts;
    t += fmt::format(
        "contacts       true {}  called {}  P {:.3f}  R {:.3f}  F1 {:.3f}  F1 without the {} pairs at 0 < gap < 1 "
        "vox: {:.3f}; called at gap ≥ 1 vox: {}\n"
        "               the target's truth (contact at gap ≤ {} vox, none at ≥ {}): P {:.3f}  R {:.3f}  F1 {:.3f} "
        "(target ≥ 0.98{})\n",
        c.true_contacts, c.called, c.precision, c.recall, c.f1, c.near_misses, c.f1_resolved, c.false_far,
        kTargetContactGap, kTargetApartGap, c.precision_target, c.recall_target, c.f1_target,
        c.f1_target >= 0.98 ? ": met" : ": NOT MET");
  }
  if (s.floor_contacts) {
    const ContactScore& c = *s.floor_contacts;
    t += fmt::format("floor contacts true {}  called {}  P {:.3f}  R {:.3f}  F1 {:.3f}; called at gap ≥ 1 vox: {}\n",
                     c.true_contacts, c.called, c.precision, c.recall, c.f1, c.false_far);
  }
  return t;
}

nlohmann::json score_json(const AnalysisScore& s) {
  auto pj = [](const Percentiles& p) { return nlohmann::json{{"median", p.median}, {"p95", p.p95}, {"max", p.max}}; };
  nlohmann::json j = {{"true", s.n_true},       {"found", s.n_found},         {"matched", s.matched},
                      {"missed", s.missed},     {"false", s.spurious},        {"fragments", s.fragments},
                      {"centre_vox", pj(s.centre_vox)}};
  if (!s.spheres) {
    j["orientation_deg"] = pj(s.orientation_deg);
    j["bend_deg"] = pj(s.bend_deg);
    j["bend_angles_scored"] = s.n_bends;
    j["min_overlap"] = s.min_overlap;
  }
  if (s.n_sizes) j["size_d_vox"] = pj(s.size_d_vox), j["sizes_scored"] = s.n_sizes;
  auto cj = [](const ContactScore& c) {
    return nlohmann::json{{"true", c.true_contacts},        {"called", c.called},
                          {"tp", c.tp},                     {"fp", c.fp},
                          {"fn", c.fn},                     {"precision", c.precision},
                          {"recall", c.recall},             {"f1", c.f1},
                          {"f1_resolved", c.f1_resolved},   {"near_misses", c.near_misses},
                          {"called_near_misses", c.called_near_misses}, {"false_far", c.false_far},
                          {"precision_target", c.precision_target}, {"recall_target", c.recall_target},
                          {"f1_target", c.f1_target}};
  };
  if (s.contacts) j["contacts"] = cj(*s.contacts);
  if (s.floor_contacts) j["floor_contacts"] = cj(*s.floor_contacts);
  return j;
}

}  // namespace ct
