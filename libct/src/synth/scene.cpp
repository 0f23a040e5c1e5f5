// Scene JSON reading / writing and validation. Format documented in ct/synth/scene.hpp.
#include "ct/synth/scene.hpp"

#include <cmath>
#include <fstream>
#include <numbers>
#include <algorithm>
#include <map>
#include <set>
#include <sstream>
#include <system_error>

#include <fmt/core.h>

#include "ct/error.hpp"

namespace ct::synth {

namespace {

using nlohmann::json;

// A cursor into the JSON tree that knows its key path, for messages naming the culprit.
struct Ctx {
  const std::string& source;
  std::string key;
  [[noreturn]] void fail(const std::string& what) const {
    throw InputError(fmt::format("scene file {}: key '{}': {}", source, key, what));
  }
  Ctx at(const std::string& k) const { return {source, key.empty() ? k : key + "." + k}; }
  Ctx at(std::size_t i) const { return {source, key + "[" + std::to_string(i) + "]"}; }
};

const json& member(const json& j, const Ctx& c, const char* name) {
  if (!j.is_object()) c.fail("expected an object");
  auto it = j.find(name);
  if (it == j.end()) c.at(name).fail("missing");
  return *it;
}

double num(const json& j, const Ctx& c) {
  if (!j.is_number()) c.fail(std::string("expected a number, found ") + j.type_name());
  double v = j.get<double>();
  if (!std::isfinite(v)) c.fail("not finite");
  return v;
}

std::int64_t integer(const json& j, const Ctx& c) {
  if (!j.is_number_integer()) c.fail(std::string("expected an integer, found ") + j.dump());
  return j.get<std::int64_t>();
}

Eigen::Vector3d vec3(const json& j, const Ctx& c) {
  if (!j.is_array() || j.size() != 3) c.fail("expected an array of 3 numbers, found " + j.dump());
  return {num(j[0], c.at(0)), num(j[1], c.at(1)), num(j[2], c.at(2))};
}

Eigen::Vector3d unit3(const json& j, const Ctx& c) {
  Eigen::Vector3d v = vec3(j, c);
  double n = v.norm();
  if (n < 1e-12) c.fail("expected a non-zero direction");
  if (std::abs(n - 1.0) > 1e-6) c.fail(fmt::format("expected a unit vector, found norm {}", n));
  return v / n;
}

json jvec(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

bool orthonormal(const Eigen::Matrix3d& R, double tol) {
  return (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff() <= tol && R.determinant() > 0;
}

json shape_to_json(const StarShape& sh) {
  json j;
  StarShape hx = sh.is_sphere() ? sh : StarShape::hexapod(sh.d_mm, sh.L_mm);
  if (sh.is_sphere()) {
    j["kind"] = "sphere";
    j["d_mm"] = sh.d_mm;
    return j;
  }
  bool is_hex = hx.arms.size() == sh.arms.size();
  for (std::size_t a = 0; is_hex && a < sh.arms.size(); ++a) is_hex = (hx.arms[a] - sh.arms[a]).norm() < 1e-15;
  j["kind"] = is_hex ? "hexapod" : "star";
  j["d_mm"] = sh.d_mm;
  j["L_mm"] = sh.L_mm;
  if (!is_hex) {
    j["arms"] = json::array();
    for (const auto& a : sh.arms) j["arms"].push_back(jvec(a));
  }
  return j;
}

StarShape shape_from_json(const json& j, const Ctx& c) {
  const json& kind = member(j, c, "kind");
  if (!kind.is_string()) c.at("kind").fail("expected a string");
  std::string k = kind.get<std::string>();
  double d = num(member(j, c, "d_mm"), c.at("d_mm"));
  if (!(d > 0)) c.at("d_mm").fail(fmt::format("expected d_mm > 0, found {}", d));
  if (k == "sphere") return StarShape::sphere(d);
  double L = num(member(j, c, "L_mm"), c.at("L_mm"));
  if (!(L >= d)) c.at("L_mm").fail(fmt::format("expected L_mm >= d_mm = {}, found {}", d, L));
  if (k == "hexapod") return StarShape::hexapod(d, L);
  if (k == "star") {
    StarShape s;
    s.d_mm = d;
    s.L_mm = L;
    const json& arms = member(j, c, "arms");
    Ctx ca = c.at("arms");
    if (!arms.is_array() || arms.empty()) ca.fail("expected a non-empty array of unit vectors");
    for (std::size_t a = 0; a < arms.size(); ++a) s.arms.push_back(unit3(arms[a], ca.at(a)));
    return s;
  }
  c.at("kind").fail("expected \"hexapod\", \"sphere\" or \"star\", found \"" + k + "\"");
}

}  // namespace

bool SceneParticle::bent() const {
  for (const auto& b : bends)
    if (!b.straight()) return true;
  return false;
}

Eigen::Vector3d arm_dir_lab(const Scene& s, const SceneParticle& p, int a) {
  return p.R * s.shapes.at(static_cast<std::size_t>(p.shape)).arms.at(static_cast<std::size_t>(a));
}

ArmCurve arm_curve(const StarShape& shape, int a, const ArmBend* bend) {
  ArmCurve c;
  c.a = shape.arms.at(static_cast<std::size_t>(a));
  c.h_mm = shape.arm_half_length_mm();
  c.start_mm = c.h_mm;
  if (bend && !bend->straight() && bend->start_mm < c.h_mm) {
    c.start_mm = bend->start_mm;
    c.phi_rad = std::abs(bend->tip_angle_deg) * std::numbers::pi / 180.0;
    c.n = (bend->tip_angle_deg > 0 ? 1.0 : -1.0) * bend->bend_dir_body;
  }
  return c;
}

Eigen::Vector3d ArmCurve::point(double sigma) const {
  sigma = std::clamp(sigma, 0.0, h_mm);
  if (straight() || sigma <= start_mm) return sigma * a;
  const double Rc = arc_radius_mm(), t = (sigma - start_mm) / Rc;
  return start_mm * a + Rc * std::sin(t) * a + Rc * (1.0 - std::cos(t)) * n;
}

Eigen::Vector3d ArmCurve::tangent(double sigma) const {
  sigma = std::clamp(sigma, 0.0, h_mm);
  if (straight() || sigma <= start_mm) return a;
  const double t = (sigma - start_mm) / arc_radius_mm();
  return std::cos(t) * a + std::sin(t) * n;
}

double ArmCurve::distance_mm(const Eigen::Vector3d& p) const {
  // straight part [0, start]
  const double ts = std::clamp(p.dot(a), 0.0, start_mm);
  double d2 = (p - ts * a).squaredNorm();
  if (straight()) return std::sqrt(d2);
  // arc: centre C = start·a + Rc·n; points C + Rc(−n cos θ + a sin θ), θ ∈ [0, φ]
  const double Rc = arc_radius_mm();
  const Eigen::Vector3d q = p - (start_mm * a + Rc * n);
  const double qa = q.dot(a), qn = q.dot(n);
  const double z2 = std::max(0.0, q.squaredNorm() - qa * qa - qn * qn);  // off-plane part
  const double theta = std::atan2(qa, -qn);
  if (theta >= 0 && theta <= phi_rad) {
    const double rho = std::sqrt(qa * qa + qn * qn);
    d2 = std::min(d2, (rho - Rc) * (rho - Rc) + z2);
  } else {
    d2 = std::min(d2, (p - point(h_mm)).squaredNorm());  // the arc start is covered by the straight part's end
    d2 = std::min(d2, (p - start_mm * a).squaredNorm());
  }
  return std::sqrt(d2);
}

double ArmCurve::closest_sigma_mm(const Eigen::Vector3d& p) const {
  double best_s = std::clamp(p.dot(a), 0.0, start_mm);
  if (straight()) return best_s;
  double best = (p - best_s * a).squaredNorm();
  const double Rc = arc_radius_mm();
  const Eigen::Vector3d q = p - (start_mm * a + Rc * n);
  const double theta = std::atan2(q.dot(a), -q.dot(n));
  auto consider = [&](double sig) {
    const double d2 = (p - point(sig)).squaredNorm();
    if (d2 < best) {
      best = d2;
      best_s = sig;
    }
  };
  if (theta >= 0 && theta <= phi_rad) consider(start_mm + theta * Rc);
  consider(h_mm);
  return best_s;
}

double signed_distance_bent_mm(const StarShape& shape, const std::vector<ArmBend>& bends, const Eigen::Vector3d& p) {
  if (shape.is_sphere() || bends.empty()) return signed_distance_mm(shape, p);
  double best = p.norm();
  for (int a = 0; a < shape.n_arms(); ++a)
    best = std::min(best, arm_curve(shape, a, &bends[static_cast<std::size_t>(a)]).distance_mm(p));
  return best - shape.radius_mm();
}

Scene with_cantilever_bends(const Scene& s, double E_pa, double clamp_mm, double max_tip_deg) {
  if (!(E_pa > 0) || !std::isfinite(E_pa))
    throw ParameterError(fmt::format("cantilever bends: youngs_modulus_pa must be > 0, found {}", E_pa));
  if (!(max_tip_deg > 0 && max_tip_deg < 180))
    throw ParameterError(fmt::format("cantilever bends: max_tip_deg must be in (0, 180), found {}", max_tip_deg));
  validate_scene(s);
  Scene out = s;
  std::map<std::int64_t, std::size_t> pos;
  for (std::size_t i = 0; i < s.particles.size(); ++i) pos[s.particles[i].id] = i;
  // summed slope vectors (body frame) per particle and arm
  std::vector<std::vector<Eigen::Vector3d>> slope(s.particles.size());
  for (std::size_t i = 0; i < s.particles.size(); ++i)
    slope[i].assign(s.shapes[static_cast<std::size_t>(s.particles[i].shape)].arms.size(), Eigen::Vector3d::Zero());
  auto load = [&](std::int64_t id, int arm, const Eigen::Vector3d& point, const Eigen::Vector3d& F) {
    auto it = pos.find(id);
    if (it == pos.end()) return;
    const SceneParticle& p = s.particles[it->second];
    const StarShape& sh = s.shapes[static_cast<std::size_t>(p.shape)];
    if (sh.is_sphere() || arm < 0 || arm >= sh.n_arms()) return;
    const double h = sh.arm_half_length_mm(), c0 = clamp_mm >= 0 ? std::min(clamp_mm, h) : std::min(0.5 * sh.d_mm, h);
    const Eigen::Vector3d ab = sh.arms[static_cast<std::size_t>(arm)];
    const Eigen::Vector3d Fb = p.R.transpose() * F, xb = p.R.transpose() * (point - p.centre_mm);
    const double xi = std::clamp(xb.dot(ab), c0, h), a = xi - c0;
    const Eigen::Vector3d Fperp = Fb - Fb.dot(ab) * ab;
    const double EI = E_pa * 1e-6 * std::numbers::pi * std::pow(sh.d_mm, 4) / 64.0;  // N·mm²
    slope[it->second][static_cast<std::size_t>(arm)] += Fperp * (a * a / (2.0 * EI));
  };
  for (const auto& c : s.contacts) {
    load(c.a, c.arm_a, c.point_mm, -c.force_n);
    if (c.b >= 0) load(c.b, c.arm_b, c.point_mm, c.force_n);
  }
  int capped = 0;
  for (std::size_t i = 0; i < s.particles.size(); ++i) {
    SceneParticle& p = out.particles[i];
    const StarShape& sh = s.shapes[static_cast<std::size_t>(p.shape)];
    const double h = sh.arm_half_length_mm(), c0 = clamp_mm >= 0 ? std::min(clamp_mm, h) : std::min(0.5 * sh.d_mm, h);
    for (std::size_t a = 0; a < slope[i].size(); ++a) {
      const double phi = slope[i][a].norm();
      if (!(phi > 0)) continue;
      if (p.bends.empty()) p.bends.assign(sh.arms.size(), ArmBend{});
      double deg = phi * 180.0 / std::numbers::pi;
      if (deg > max_tip_deg) {
        deg = max_tip_deg;
        ++capped;
      }
      p.bends[a] = {deg, slope[i][a] / phi, c0};
    }
  }
  out.meta["cantilever_capped_arms"] = capped;
  out.meta["cantilever_youngs_modulus_pa"] = E_pa;
  return out;
}

void validate_scene(const Scene& s) {
  const auto& g = s.volume;
  if (g.shape.nz < 0 || g.shape.ny < 0 || g.shape.nx < 0)
    throw ParameterError("scene volume shape " + to_string(g.shape) + " has a negative extent");
  if (!(g.voxel_mm > 0) || !std::isfinite(g.voxel_mm))
    throw ParameterError(fmt::format("scene volume voxel_mm must be > 0, found {}", g.voxel_mm));
  for (std::size_t i = 0; i < s.shapes.size(); ++i) {
    const auto& sh = s.shapes[i];
    if (!(sh.d_mm > 0) || !(sh.L_mm >= sh.d_mm))
      throw ParameterError(fmt::format("scene shapes[{}]: need 0 < d_mm <= L_mm, found d {} L {}", i, sh.d_mm, sh.L_mm));
  }
  std::set<std::int64_t> ids;
  for (std::size_t i = 0; i < s.particles.size(); ++i) {
    const auto& p = s.particles[i];
    if (p.id < 0) throw ParameterError(fmt::format("scene particles[{}].id must be >= 0, found {}", i, p.id));
    if (!ids.insert(p.id).second) throw ParameterError(fmt::format("scene particles[{}].id {} is not unique", i, p.id));
    if (p.shape < 0 || static_cast<std::size_t>(p.shape) >= s.shapes.size())
      throw ParameterError(fmt::format("scene particles[{}].shape {} out of range [0, {})", i, p.shape, s.shapes.size()));
    if (!p.centre_mm.allFinite()) throw ParameterError(fmt::format("scene particles[{}].centre_mm not finite", i));
    if (!orthonormal(p.R, 1e-6))
      throw ParameterError(fmt::format("scene particles[{}].rotation is not a rotation (orthonormal, det +1)", i));
    const auto& sh = s.shapes[static_cast<std::size_t>(p.shape)];
    if (!p.bends.empty() && p.bends.size() != sh.arms.size())
      throw ParameterError(fmt::format("scene particles[{}].bends has {} entries, the shape has {} arms", i,
                                       p.bends.size(), sh.arms.size()));
    for (std::size_t a = 0; a < p.bends.size(); ++a) {
      const auto& b = p.bends[a];
      if (b.straight()) continue;
      if (!(std::abs(b.tip_angle_deg) < 180.0))
        throw ParameterError(fmt::format("scene particles[{}] arm {}: |tip_angle_deg| must be < 180, found {}", i, a,
                                         b.tip_angle_deg));
      if (std::abs(b.bend_dir_body.norm() - 1.0) > 1e-6 || std::abs(b.bend_dir_body.dot(sh.arms[a])) > 1e-6)
        throw ParameterError(fmt::format("scene particles[{}] arm {}: bend_dir_body must be a unit vector ⟂ the arm", i, a));
      if (!(b.start_mm >= 0) || b.start_mm > sh.arm_half_length_mm() + 1e-12)
        throw ParameterError(fmt::format("scene particles[{}] arm {}: start_mm must be in [0, h = {}], found {}", i, a,
                                         sh.arm_half_length_mm(), b.start_mm));
    }
  }
  for (std::size_t t = 0; t < s.tubes.size(); ++t) {
    const auto& tb = s.tubes[t];
    if (!(tb.inner_radius_mm > 0) || !(tb.outer_radius_mm >= tb.inner_radius_mm))
      throw ParameterError(fmt::format("scene tubes[{}]: need 0 < inner_radius_mm <= outer_radius_mm, found {} {}", t,
                                       tb.inner_radius_mm, tb.outer_radius_mm));
    if (std::abs(tb.axis_dir.norm() - 1.0) > 1e-6)
      throw ParameterError(fmt::format("scene tubes[{}].axis_dir must be a unit vector", t));
  }
  if (s.floor && !(s.floor->thickness_mm >= 0))
    throw ParameterError(fmt::format("scene floor.thickness_mm must be >= 0, found {}", s.floor->thickness_mm));
}

nlohmann::json scene_to_json(const Scene& s) {
  json j;
  j["format"] = "ct-scene";
  j["version"] = 1;
  j["volume"] = {{"shape", json::array({s.volume.shape.nz, s.volume.shape.ny, s.volume.shape.nx})},
                 {"voxel_mm", s.volume.voxel_mm},
                 {"origin_mm", jvec(s.volume.origin_mm)}};
  j["shapes"] = json::array();
  for (const auto& sh : s.shapes) j["shapes"].push_back(shape_to_json(sh));
  j["particles"] = json::array();
  for (const auto& p : s.particles) {
    json jp;
    jp["id"] = p.id;
    jp["shape"] = p.shape;
    jp["centre_mm"] = jvec(p.centre_mm);
    jp["rotation"] = json::array();
    for (int r = 0; r < 3; ++r) jp["rotation"].push_back(json::array({p.R(r, 0), p.R(r, 1), p.R(r, 2)}));
    if (p.bent()) {
      jp["bends"] = json::array();
      for (std::size_t a = 0; a < p.bends.size(); ++a) {
        const auto& b = p.bends[a];
        if (b.straight()) continue;
        jp["bends"].push_back({{"arm", a},
                               {"tip_angle_deg", b.tip_angle_deg},
                               {"bend_dir_body", jvec(b.bend_dir_body)},
                               {"start_mm", b.start_mm}});
      }
    }
    j["particles"].push_back(std::move(jp));
  }
  if (!s.tubes.empty()) {
    j["tubes"] = json::array();
    for (const auto& t : s.tubes) {
      json jt = {{"axis_point_mm", jvec(t.axis_point_mm)},
                 {"axis_dir", jvec(t.axis_dir)},
                 {"inner_radius_mm", t.inner_radius_mm},
                 {"outer_radius_mm", t.outer_radius_mm}};
      if (t.extent_mm) jt["extent_mm"] = json::array({t.extent_mm->first, t.extent_mm->second});
      j["tubes"].push_back(std::move(jt));
    }
  }
  if (s.floor) j["floor"] = {{"z_mm", s.floor->z_mm}, {"thickness_mm", s.floor->thickness_mm}};
  if (!s.contacts.empty()) {
    j["contacts"] = json::array();
    for (const auto& c : s.contacts)
      j["contacts"].push_back({{"a", c.a},
                               {"b", c.b},
                               {"arm_a", c.arm_a},
                               {"arm_b", c.arm_b},
                               {"point_mm", jvec(c.point_mm)},
                               {"normal", jvec(c.normal)},
                               {"force_n", jvec(c.force_n)},
                               {"overlap_mm", c.overlap_mm}});
  }
  if (!s.meta.empty()) j["meta"] = s.meta;
  return j;
}

Scene scene_from_json(const nlohmann::json& j, const std::string& source) {
  Ctx root{source, ""};
  if (!j.is_object()) root.fail("the document must be a JSON object");
  {
    const json& f = member(j, root, "format");
    if (f != "ct-scene") root.at("format").fail("expected \"ct-scene\", found " + f.dump());
    std::int64_t v = integer(member(j, root, "version"), root.at("version"));
    if (v != 1) root.at("version").fail(fmt::format("expected 1, found {}", v));
  }
  Scene s;
  {
    Ctx c = root.at("volume");
    const json& jv = member(j, root, "volume");
    const json& sh = member(jv, c, "shape");
    if (!sh.is_array() || sh.size() != 3) c.at("shape").fail("expected [nz, ny, nx], found " + sh.dump());
    index_t n[3];
    for (int i = 0; i < 3; ++i) {
      n[i] = integer(sh[static_cast<std::size_t>(i)], c.at("shape").at(static_cast<std::size_t>(i)));
      if (n[i] < 0) c.at("shape").fail("negative extent " + sh.dump());
    }
    s.volume.shape = {n[0], n[1], n[2]};
    s.volume.voxel_mm = num(member(jv, c, "voxel_mm"), c.at("voxel_mm"));
    if (!(s.volume.voxel_mm > 0)) c.at("voxel_mm").fail(fmt::format("expected > 0, found {}", s.volume.voxel_mm));
    s.volume.origin_mm = vec3(member(jv, c, "origin_mm"), c.at("origin_mm"));
  }
  {
    Ctx c = root.at("shapes");
    const json& js = member(j, root, "shapes");
    if (!js.is_array()) c.fail("expected an array");
    for (std::size_t i = 0; i < js.size(); ++i) s.shapes.push_back(shape_from_json(js[i], c.at(i)));
  }
  {
    Ctx c = root.at("particles");
    const json& jps = member(j, root, "particles");
    if (!jps.is_array()) c.fail("expected an array");
    std::set<std::int64_t> ids;
    for (std::size_t i = 0; i < jps.size(); ++i) {
      Ctx ci = c.at(i);
      const json& jp = jps[i];
      SceneParticle p;
      p.id = integer(member(jp, ci, "id"), ci.at("id"));
      if (p.id < 0) ci.at("id").fail(fmt::format("expected >= 0, found {}", p.id));
      if (!ids.insert(p.id).second) ci.at("id").fail(fmt::format("duplicate id {}", p.id));
      std::int64_t sh = integer(member(jp, ci, "shape"), ci.at("shape"));
      if (sh < 0 || static_cast<std::size_t>(sh) >= s.shapes.size())
        ci.at("shape").fail(fmt::format("index {} out of range [0, {})", sh, s.shapes.size()));
      p.shape = static_cast<int>(sh);
      p.centre_mm = vec3(member(jp, ci, "centre_mm"), ci.at("centre_mm"));
      const json& jr = member(jp, ci, "rotation");
      Ctx cr = ci.at("rotation");
      if (!jr.is_array() || jr.size() != 3) cr.fail("expected 3 rows of 3 numbers");
      for (int r = 0; r < 3; ++r) p.R.row(r) = vec3(jr[static_cast<std::size_t>(r)], cr.at(static_cast<std::size_t>(r))).transpose();
      if (!orthonormal(p.R, 1e-6)) cr.fail("not a rotation matrix (orthonormal to 1e-6, det +1)");
      // Re-orthonormalise (SVD polar factor) so that downstream geometry is exact to rounding; a matrix that is
      // already orthonormal to 1e-13 is kept as written (so that read → write reproduces the file).
      if (!orthonormal(p.R, 1e-13)) {
        Eigen::JacobiSVD<Eigen::Matrix3d> svd(p.R, Eigen::ComputeFullU | Eigen::ComputeFullV);
        p.R = svd.matrixU() * svd.matrixV().transpose();
      }
      const StarShape& shape = s.shapes[static_cast<std::size_t>(p.shape)];
      if (auto it = jp.find("bends"); it != jp.end()) {
        Ctx cb = ci.at("bends");
        if (!it->is_array()) cb.fail("expected an array");
        if (!it->empty()) p.bends.assign(shape.arms.size(), ArmBend{});
        for (std::size_t q = 0; q < it->size(); ++q) {
          Ctx cq = cb.at(q);
          const json& jb = (*it)[q];
          std::int64_t a = integer(member(jb, cq, "arm"), cq.at("arm"));
          if (a < 0 || static_cast<std::size_t>(a) >= shape.arms.size())
            cq.at("arm").fail(fmt::format("arm {} out of range [0, {})", a, shape.arms.size()));
          ArmBend b;
          b.tip_angle_deg = num(member(jb, cq, "tip_angle_deg"), cq.at("tip_angle_deg"));
          if (!(std::abs(b.tip_angle_deg) < 180.0)) cq.at("tip_angle_deg").fail("expected |tip| < 180");
          b.bend_dir_body = unit3(member(jb, cq, "bend_dir_body"), cq.at("bend_dir_body"));
          const Eigen::Vector3d& ad = shape.arms[static_cast<std::size_t>(a)];
          if (std::abs(b.bend_dir_body.dot(ad)) > 1e-6) cq.at("bend_dir_body").fail("not perpendicular to the arm");
          b.bend_dir_body = (b.bend_dir_body - b.bend_dir_body.dot(ad) * ad).normalized();
          if (auto st = jb.find("start_mm"); st != jb.end()) b.start_mm = num(*st, cq.at("start_mm"));
          if (!(b.start_mm >= 0) || b.start_mm > shape.arm_half_length_mm() + 1e-12)
            cq.at("start_mm").fail(fmt::format("expected in [0, h = {}], found {}", shape.arm_half_length_mm(), b.start_mm));
          p.bends[static_cast<std::size_t>(a)] = b;
        }
      }
      s.particles.push_back(std::move(p));
    }
  }
  if (auto it = j.find("tubes"); it != j.end()) {
    Ctx c = root.at("tubes");
    if (!it->is_array()) c.fail("expected an array");
    for (std::size_t t = 0; t < it->size(); ++t) {
      Ctx ct = c.at(t);
      const json& jt = (*it)[t];
      Tube tb;
      tb.axis_point_mm = vec3(member(jt, ct, "axis_point_mm"), ct.at("axis_point_mm"));
      tb.axis_dir = unit3(member(jt, ct, "axis_dir"), ct.at("axis_dir"));
      tb.inner_radius_mm = num(member(jt, ct, "inner_radius_mm"), ct.at("inner_radius_mm"));
      tb.outer_radius_mm = num(member(jt, ct, "outer_radius_mm"), ct.at("outer_radius_mm"));
      if (!(tb.inner_radius_mm > 0) || !(tb.outer_radius_mm >= tb.inner_radius_mm))
        ct.fail(fmt::format("need 0 < inner_radius_mm <= outer_radius_mm, found {} {}", tb.inner_radius_mm,
                            tb.outer_radius_mm));
      if (auto e = jt.find("extent_mm"); e != jt.end()) {
        Ctx ce = ct.at("extent_mm");
        if (!e->is_array() || e->size() != 2) ce.fail("expected [t0, t1]");
        double t0 = num((*e)[0], ce.at(0)), t1 = num((*e)[1], ce.at(1));
        if (!(t0 <= t1)) ce.fail("expected t0 <= t1");
        tb.extent_mm = std::make_pair(t0, t1);
      }
      s.tubes.push_back(tb);
    }
  }
  if (auto it = j.find("floor"); it != j.end() && !it->is_null()) {
    Ctx c = root.at("floor");
    Floor f;
    f.z_mm = num(member(*it, c, "z_mm"), c.at("z_mm"));
    if (auto t = it->find("thickness_mm"); t != it->end()) f.thickness_mm = num(*t, c.at("thickness_mm"));
    if (!(f.thickness_mm >= 0)) c.at("thickness_mm").fail("expected >= 0");
    s.floor = f;
  }
  if (auto it = j.find("contacts"); it != j.end()) {
    Ctx c = root.at("contacts");
    if (!it->is_array()) c.fail("expected an array");
    std::set<std::int64_t> known;
    for (const auto& p : s.particles) known.insert(p.id);
    for (std::size_t q = 0; q < it->size(); ++q) {
      Ctx cq = c.at(q);
      const json& jc = (*it)[q];
      SceneContact k;
      k.a = integer(member(jc, cq, "a"), cq.at("a"));
      k.b = integer(member(jc, cq, "b"), cq.at("b"));
      if (!known.count(k.a)) cq.at("a").fail(fmt::format("particle id {} not in the scene", k.a));
      if (k.b != kWallId && k.b != kFloorId && !known.count(k.b))
        cq.at("b").fail(fmt::format("particle id {} not in the scene (walls: -1 tube, -2 floor)", k.b));
      k.arm_a = static_cast<int>(integer(member(jc, cq, "arm_a"), cq.at("arm_a")));
      k.arm_b = static_cast<int>(integer(member(jc, cq, "arm_b"), cq.at("arm_b")));
      k.point_mm = vec3(member(jc, cq, "point_mm"), cq.at("point_mm"));
      k.normal = vec3(member(jc, cq, "normal"), cq.at("normal"));
      if (auto f = jc.find("force_n"); f != jc.end()) k.force_n = vec3(*f, cq.at("force_n"));
      if (auto o = jc.find("overlap_mm"); o != jc.end()) k.overlap_mm = num(*o, cq.at("overlap_mm"));
      s.contacts.push_back(k);
    }
  }
  if (auto it = j.find("meta"); it != j.end()) s.meta = *it;
  return s;
}

json read_scene_json(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError("cannot open scene file " + path.string());
  try {
    return json::parse(in);
  } catch (const json::parse_error& e) {
    throw InputError("scene file " + path.string() + " is not valid JSON: " + e.what());
  }
}

Scene read_scene(const std::filesystem::path& path) { return scene_from_json(read_scene_json(path), path.string()); }

void write_scene(const std::filesystem::path& path, const Scene& s) {
  validate_scene(s);
  std::string text = scene_to_json(s).dump(1) + "\n";
  std::filesystem::path tmp = path;
  tmp += ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw ResourceError("cannot write scene file " + tmp.string());
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    out.flush();
    if (!out) throw ResourceError("error writing scene file " + tmp.string());
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw ResourceError("cannot rename " + tmp.string() + " to " + path.string());
  }
}

Scene with_floor_drawn(const Scene& s, double thickness_mm) {
  if (!(std::isfinite(thickness_mm) && thickness_mm > 0))
    throw ParameterError(fmt::format("floor thickness {} mm must be a finite length > 0", thickness_mm));
  Scene out = s;
  Floor f = s.floor.value_or(Floor{});
  f.thickness_mm = thickness_mm;
  out.floor = f;
  const double vx = s.volume.voxel_mm;
  if (!(vx > 0)) throw ParameterError(fmt::format("scene voxel_mm = {} must be > 0", vx));
  // slices added below so that the bottom one lies in the slab (its centre within one voxel above the slab's base)
  const double below = (s.volume.origin_mm.z() - (f.z_mm - thickness_mm)) / vx;
  if (below > 0) {
    const auto k = static_cast<index_t>(std::floor(below + 1e-9));
    out.volume.origin_mm.z() -= double(k) * vx;
    out.volume.shape.nz += k;
  }
  if (out.volume.origin_mm.z() + vx * double(out.volume.shape.nz - 1) <= f.z_mm)
    throw ParameterError(fmt::format("the floor's top surface z = {} mm lies above the volume (its top slice at {} mm)",
                                     f.z_mm, out.volume.origin_mm.z() + vx * double(out.volume.shape.nz - 1)));
  return out;
}

}  // namespace ct::synth
