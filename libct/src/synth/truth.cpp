// Ground truth of a synthetic scene. Definitions and conventions: see ct/synth/truth.hpp.
#include "ct/synth/truth.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <numbers>
#include <system_error>

#include <fmt/core.h>
#include <nlohmann/json.hpp>

#include "ct/error.hpp"
#include "ct/geometry/segment_distance.hpp"
#include "ct/units.hpp"

namespace ct::synth {

namespace {


// An arm (or a sphere's single point) in the lab frame, mm: centre c + curve (a, n rotated into the lab).
struct LabArm {
  Eigen::Vector3d c;
  ArmCurve curve;
  double r = 0;
  int arm = -1;  // −1 for a sphere
  Eigen::Vector3d point(double s) const { return c + curve.point(s); }
  double closest(const Eigen::Vector3d& p) const { return curve.closest_sigma_mm(p - c); }
  // polyline nodes in arc length: 0, start, and 64 pieces of the arc
  std::vector<double> nodes() const {
    std::vector<double> s{0.0};
    if (curve.straight()) {
      if (curve.h_mm > 0) s.push_back(curve.h_mm);
      return s;
    }
    if (curve.start_mm > 0) s.push_back(curve.start_mm);
    for (int i = 1; i <= 64; ++i) s.push_back(curve.start_mm + (curve.h_mm - curve.start_mm) * i / 64.0);
    return s;
  }
};

std::vector<LabArm> lab_arms(const Scene& sc, const SceneParticle& p) {
  const StarShape& sh = sc.shapes[static_cast<std::size_t>(p.shape)];
  std::vector<LabArm> out;
  if (sh.is_sphere()) {
    LabArm la;
    la.c = p.centre_mm;
    la.curve.h_mm = 0;
    la.curve.start_mm = 0;
    la.r = sh.radius_mm();
    out.push_back(la);
    return out;
  }
  for (int a = 0; a < sh.n_arms(); ++a) {
    LabArm la;
    la.c = p.centre_mm;
    la.curve = arm_curve(sh, a, p.bends.empty() ? nullptr : &p.bends[static_cast<std::size_t>(a)]);
    la.curve.a = p.R * la.curve.a;
    la.curve.n = p.R * la.curve.n;
    la.r = sh.radius_mm();
    la.arm = a;
    out.push_back(la);
  }
  return out;
}

struct Closest {
  Eigen::Vector3d pa, pb;
  double dist;
};

// Closest points between two centrelines: exact for straight ones; polyline + alternating projections otherwise.
Closest closest_curves(const LabArm& A, const LabArm& B) {
  if (A.curve.straight() && B.curve.straight()) {
    const auto r = closest_points_segments(A.c, A.point(A.curve.h_mm), B.c, B.point(B.curve.h_mm));
    return {r.point_a, r.point_b, r.distance};
  }
  const auto na = A.nodes(), nb = B.nodes();
  double best = std::numeric_limits<double>::infinity();
  Eigen::Vector3d pa = A.c, pb = B.c;
  auto seg_pairs = [&](const std::vector<double>& n, const LabArm& X) {
    std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> s;
    if (n.size() == 1) s.emplace_back(X.point(0), X.point(0));
    for (std::size_t i = 0; i + 1 < n.size(); ++i) s.emplace_back(X.point(n[i]), X.point(n[i + 1]));
    return s;
  };
  const auto sa = seg_pairs(na, A), sb = seg_pairs(nb, B);
  for (const auto& x : sa)
    for (const auto& y : sb) {
      const auto r = closest_points_segments(x.first, x.second, y.first, y.second);
      if (r.distance < best) {
        best = r.distance;
        pa = r.point_a;
        pb = r.point_b;
      }
    }
  // refine on the true curves
  pa = A.point(A.closest(pb));
  for (int it = 0; it < 200; ++it) {
    const Eigen::Vector3d nb2 = B.point(B.closest(pa));
    const Eigen::Vector3d na2 = A.point(A.closest(nb2));
    const double move = (nb2 - pb).norm() + (na2 - pa).norm();
    pb = nb2;
    pa = na2;
    if (move < 1e-12) break;
  }
  return {pa, pb, (pa - pb).norm()};
}

// max (or min) over the centreline of f(σ): exact at the ends of straight pieces (f convex or linear there);
// for arcs 256 samples + golden-section refinement around the best.
template <class F>
std::pair<double, double> extremum_along(const LabArm& X, F&& f, bool maximise) {
  auto better = [&](double u, double v) { return maximise ? u > v : u < v; };
  double bs = 0, bv = f(0.0);
  auto consider = [&](double s) {
    const double v = f(s);
    if (better(v, bv)) {
      bv = v;
      bs = s;
    }
  };
  consider(X.curve.start_mm);
  consider(X.curve.h_mm);
  if (!X.curve.straight()) {
    const int m = 256;
    const double s0 = X.curve.start_mm, len = X.curve.h_mm - s0;
    int bi = -1;
    for (int i = 0; i <= m; ++i) {
      const double s = s0 + len * i / m;
      const double v = f(s);
      if (better(v, bv)) {
        bv = v;
        bs = s;
        bi = i;
      }
    }
    if (bi >= 0) {
      double lo = s0 + len * std::max(0, bi - 1) / m, hi = s0 + len * std::min(m, bi + 1) / m;
      const double g = 0.5 * (std::sqrt(5.0) - 1);
      double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo), f1 = f(x1), f2 = f(x2);
      for (int it = 0; it < 100 && hi - lo > 1e-13; ++it) {
        if (better(f1, f2)) {
          hi = x2;
          x2 = x1;
          f2 = f1;
          x1 = hi - g * (hi - lo);
          f1 = f(x1);
        } else {
          lo = x1;
          x1 = x2;
          f1 = f2;
          x2 = lo + g * (hi - lo);
          f2 = f(x2);
        }
      }
      consider(0.5 * (lo + hi));
    }
  }
  return {bs, bv};
}

void add_flag(std::string& f, const char* x) {
  if (!f.empty()) f += "|";
  f += x;
}

void write_atomic(const std::filesystem::path& path, const std::string& text) {
  std::filesystem::path tmp = path;
  tmp += ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw ResourceError("cannot write " + tmp.string());
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    out.flush();
    if (!out) throw ResourceError("error writing " + tmp.string());
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw ResourceError("cannot rename " + tmp.string() + " to " + path.string());
  }
}

std::string id_b_str(std::int64_t b) {
  if (b == kWallId) return "wall";
  if (b == kFloorId) return "floor";
  return std::to_string(b);
}

}  // namespace

Eigen::Vector3d fit_arm_direction(const StarShape& shape, int a, const ArmBend* bend, double from_mm, double to_mm,
                                  int samples) {
  if (samples < 2) throw ParameterError(fmt::format("truth samples_per_arm must be >= 2, found {}", samples));
  const ArmCurve c = arm_curve(shape, a, bend);
  // |p(σ)| increases strictly with σ (straight part, then an arc of turn < 180° starting tangent to the radius),
  // so the radial range is an arc-length interval [σ0, σ1]; find its ends by bisection, then sample midpoints.
  auto sigma_at = [&](double rad) {
    if (rad <= 0) return 0.0;
    if (rad >= c.tip().norm()) return c.h_mm;
    double lo = 0, hi = c.h_mm;
    for (int it = 0; it < 200 && hi - lo > 1e-15 * c.h_mm; ++it) {
      const double mid = 0.5 * (lo + hi);
      (c.point(mid).norm() < rad ? lo : hi) = mid;
    }
    return 0.5 * (lo + hi);
  };
  const double s0 = sigma_at(from_mm), s1 = sigma_at(to_mm);
  if (!(s1 > s0) || from_mm >= c.tip().norm())
    throw ParameterError(fmt::format("bend fit range [{}, {}] mm holds no part of arm {} (its tip is at {} mm)", from_mm,
                                     to_mm, a, c.tip().norm()));
  std::vector<Eigen::Vector3d> pts;
  pts.reserve(static_cast<std::size_t>(samples));
  for (int i = 0; i < samples; ++i) pts.push_back(c.point(s0 + (s1 - s0) * (i + 0.5) / samples));
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : pts) mean += p;
  mean /= static_cast<double>(pts.size());
  Eigen::Matrix3d C = Eigen::Matrix3d::Zero();
  for (const auto& p : pts) C += (p - mean) * (p - mean).transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(C);
  Eigen::Vector3d u = es.eigenvectors().col(2).normalized();
  if (u.dot(mean) < 0 || (mean.squaredNorm() == 0 && u.dot(c.a) < 0)) u = -u;
  return u;
}

std::array<double, 12> true_bend_angles_deg(const StarShape& hx, const std::vector<ArmBend>& bends, double from_mm,
                                            double to_mm, int samples) {
  if (hx.n_arms() != 6) throw ParameterError(fmt::format("true bend angles need a hexapod (6 arms), found {} arms", hx.n_arms()));
  std::array<Eigen::Vector3d, 6> u;
  for (int a = 0; a < 6; ++a)
    u[static_cast<std::size_t>(a)] =
        fit_arm_direction(hx, a, bends.empty() ? nullptr : &bends[static_cast<std::size_t>(a)], from_mm, to_mm, samples);
  std::array<double, 12> th{};
  for (std::size_t q = 0; q < 12; ++q) {
    const auto [a, b] = kHexapodArmPairs[q];
    // 90° − acos(x) = asin(x): the same value, better conditioned near 90°
    th[q] = std::asin(std::clamp(u[static_cast<std::size_t>(a)].dot(u[static_cast<std::size_t>(b)]), -1.0, 1.0)) * kRad2Deg;
  }
  return th;
}

Truth compute_truth(const Scene& sc, const TruthParams& prm) {
  validate_scene(sc);
  if (!(prm.near_gap_vox >= 0)) throw ParameterError(fmt::format("truth near_gap_vox must be >= 0, found {}", prm.near_gap_vox));
  Truth T;
  T.params = prm;
  const double vx = sc.volume.voxel_mm;
  const double near_mm = prm.near_gap_vox * vx;
  const Shape& vs = sc.volume.shape;

  for (const auto& p : sc.particles) {
    const StarShape& sh = sc.shapes[static_cast<std::size_t>(p.shape)];
    ParticleTruth t;
    t.id = p.id;
    t.shape = p.shape;
    t.centre_mm = p.centre_mm;
    t.centre_vox = sc.volume.to_vox(p.centre_mm);
    t.R = p.R;
    t.d_mm = sh.d_mm;
    t.L_mm = sh.L_mm;
    t.bends = p.bends;
    if (p.bent()) add_flag(t.flags, "bent");
    const Eigen::Vector3d& cv = t.centre_vox;
    if (cv.x() < -0.5 || cv.y() < -0.5 || cv.z() < -0.5 || cv.x() > vs.nx - 0.5 || cv.y() > vs.ny - 0.5 ||
        cv.z() > vs.nz - 0.5)
      add_flag(t.flags, "outside");
    if (sh.is_sphere()) {
      add_flag(t.flags, "sphere");
    } else {
      const double h = sh.arm_half_length_mm();
      double from = prm.fit_from_mm >= 0 ? prm.fit_from_mm : 0.5 * sh.d_mm;
      double to = prm.fit_to_mm >= 0 ? prm.fit_to_mm : h;
      if (prm.fit_from_mm < 0 && prm.fit_to_mm < 0 && !(h > from)) {
        from = 0;
        add_flag(t.flags, "short_arms");
      }
      t.fit_from_mm = from;
      t.fit_to_mm = to;
      if (h > 0) {
        for (int a = 0; a < sh.n_arms(); ++a)
          t.arm_line_dir.push_back(
              p.R * fit_arm_direction(sh, a, p.bends.empty() ? nullptr : &p.bends[static_cast<std::size_t>(a)], from, to,
                                      prm.samples_per_arm));
        if (sh.n_arms() == 6) {
          t.bend_deg = true_bend_angles_deg(sh, p.bends, from, to, prm.samples_per_arm);
          for (double b : t.bend_deg) t.theta_sum_deg += std::abs(b);
        }
      }
      if (sh.n_arms() != 6) add_flag(t.flags, "not_hexapod");
    }
    T.particles.push_back(std::move(t));
  }

  // particle pairs
  std::vector<std::vector<LabArm>> arms;
  std::vector<double> rb;
  for (const auto& p : sc.particles) {
    arms.push_back(lab_arms(sc, p));
    rb.push_back(bounding_radius_mm(sc.shapes[static_cast<std::size_t>(p.shape)]));
  }
  const std::size_t N = sc.particles.size();
  for (std::size_t i = 0; i < N; ++i)
    for (std::size_t j = i + 1; j < N; ++j) {
      if ((sc.particles[i].centre_mm - sc.particles[j].centre_mm).norm() > rb[i] + rb[j] + near_mm) continue;
      std::vector<ContactTruth> cand;
      for (const auto& A : arms[i])
        for (const auto& B : arms[j]) {
          const Closest c = closest_curves(A, B);
          const double gap = c.dist - A.r - B.r;
          if (!(gap < near_mm)) continue;
          ContactTruth k;
          k.a = sc.particles[i].id;
          k.b = sc.particles[j].id;
          k.arm_a = A.arm;
          k.arm_b = B.arm;
          Eigen::Vector3d n = c.pb - c.pa;
          if (n.norm() < 1e-12) n = sc.particles[j].centre_mm - sc.particles[i].centre_mm;
          if (n.norm() < 1e-12) n = Eigen::Vector3d::UnitZ();
          n.normalize();
          k.normal = n;
          k.point_mm = 0.5 * ((c.pa + A.r * n) + (c.pb - B.r * n));
          k.point_vox = sc.volume.to_vox(k.point_mm);
          k.gap_mm = gap;
          k.gap_vox = gap / vx;
          cand.push_back(k);
        }
      std::stable_sort(cand.begin(), cand.end(), [](const ContactTruth& x, const ContactTruth& y) { return x.gap_mm < y.gap_mm; });
      const double dmin = std::min(sc.shapes[static_cast<std::size_t>(sc.particles[i].shape)].d_mm,
                                   sc.shapes[static_cast<std::size_t>(sc.particles[j].shape)].d_mm);
      std::vector<ContactTruth> kept;
      for (const auto& k : cand) {
        bool distinct = true;
        for (const auto& q : kept) distinct = distinct && (q.point_mm - k.point_mm).norm() > dmin;
        if (distinct) kept.push_back(k);
      }
      T.pairs.insert(T.pairs.end(), kept.begin(), kept.end());
    }

  // walls
  for (std::size_t i = 0; i < N; ++i) {
    const double d = sc.shapes[static_cast<std::size_t>(sc.particles[i].shape)].d_mm;
    auto add_distinct = [&](std::vector<ContactTruth>& cand) {
      std::stable_sort(cand.begin(), cand.end(), [](const ContactTruth& x, const ContactTruth& y) { return x.gap_mm < y.gap_mm; });
      std::vector<ContactTruth> kept;
      for (const auto& k : cand) {
        bool distinct = true;
        for (const auto& q : kept) distinct = distinct && (q.point_mm - k.point_mm).norm() > d;
        if (distinct) kept.push_back(k);
      }
      T.pairs.insert(T.pairs.end(), kept.begin(), kept.end());
    };
    for (std::size_t t = 0; t < sc.tubes.size(); ++t) {
      const Tube& tb = sc.tubes[t];
      const Eigen::Vector3d u = tb.axis_dir.normalized();
      auto rho = [&](const Eigen::Vector3d& p) {
        const Eigen::Vector3d q = p - tb.axis_point_mm;
        return (q - q.dot(u) * u).norm();
      };
      std::vector<ContactTruth> cand;
      for (const auto& A : arms[i]) {
        const auto [s, rmax] = extremum_along(A, [&](double sg) { return rho(A.point(sg)); }, true);
        const double gap = tb.inner_radius_mm - (rmax + A.r);
        if (!(gap < near_mm)) continue;
        const Eigen::Vector3d pc = A.point(s);
        const Eigen::Vector3d q = pc - tb.axis_point_mm;
        const double ax = q.dot(u);
        if (tb.extent_mm && (ax < tb.extent_mm->first || ax > tb.extent_mm->second)) continue;
        Eigen::Vector3d n = q - ax * u;
        n = n.norm() > 1e-12 ? n.normalized() : Eigen::Vector3d(u.unitOrthogonal());
        ContactTruth k;
        k.a = sc.particles[i].id;
        k.b = kWallId;
        k.arm_a = A.arm;
        k.arm_b = static_cast<int>(t);
        k.normal = n;
        k.point_mm = tb.axis_point_mm + ax * u + 0.5 * (rmax + A.r + tb.inner_radius_mm) * n;
        k.point_vox = sc.volume.to_vox(k.point_mm);
        k.gap_mm = gap;
        k.gap_vox = gap / vx;
        cand.push_back(k);
      }
      add_distinct(cand);
    }
    if (sc.floor) {
      std::vector<ContactTruth> cand;
      for (const auto& A : arms[i]) {
        const auto [s, zmin] = extremum_along(A, [&](double sg) { return A.point(sg).z(); }, false);
        const double gap = zmin - A.r - sc.floor->z_mm;
        if (!(gap < near_mm)) continue;
        const Eigen::Vector3d pc = A.point(s);
        ContactTruth k;
        k.a = sc.particles[i].id;
        k.b = kFloorId;
        k.arm_a = A.arm;
        k.arm_b = -1;
        k.normal = -Eigen::Vector3d::UnitZ();
        k.point_mm = {pc.x(), pc.y(), 0.5 * (zmin - A.r + sc.floor->z_mm)};
        k.point_vox = sc.volume.to_vox(k.point_mm);
        k.gap_mm = gap;
        k.gap_vox = gap / vx;
        cand.push_back(k);
      }
      add_distinct(cand);
    }
  }
  return T;
}

void write_truth(const std::filesystem::path& dir, const Truth& T) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw ResourceError("cannot create truth folder " + dir.string() + ": " + ec.message());
  using nlohmann::json;
  auto jv = [](const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); };
  json j;
  j["format"] = "ct-truth";
  j["version"] = 1;
  j["params"] = {{"fit_from_mm", T.params.fit_from_mm},
                 {"fit_to_mm", T.params.fit_to_mm},
                 {"fit_range_rule", "distance from the particle centre in [fit_from_mm, fit_to_mm]; defaults d/2 .. L/2 - d/2"},
                 {"samples_per_arm", T.params.samples_per_arm},
                 {"near_gap_vox", T.params.near_gap_vox}};
  j["particles"] = json::array();
  std::string pcsv = "id,x,y,z,r00,r01,r02,r10,r11,r12,r20,r21,r22,overlap";
  for (int q = 0; q < 12; ++q) pcsv += fmt::format(",bend_{}", q);
  pcsv += ",theta_sum,flags\n";
  for (const auto& t : T.particles) {
    json jp = {{"id", t.id},
               {"shape", t.shape},
               {"centre_vox", jv(t.centre_vox)},
               {"centre_mm", jv(t.centre_mm)},
               {"rotation", json::array({jv(t.R.row(0).transpose()), jv(t.R.row(1).transpose()), jv(t.R.row(2).transpose())})},
               {"d_mm", t.d_mm},
               {"L_mm", t.L_mm},
               {"fit_from_mm", t.fit_from_mm},
               {"fit_to_mm", t.fit_to_mm},
               {"bend_deg", t.bend_deg},
               {"theta_sum_deg", t.theta_sum_deg},
               {"flags", t.flags}};
    jp["bends"] = json::array();
    for (std::size_t a = 0; a < t.bends.size(); ++a)
      if (!t.bends[a].straight())
        jp["bends"].push_back({{"arm", a},
                               {"tip_angle_deg", t.bends[a].tip_angle_deg},
                               {"bend_dir_body", jv(t.bends[a].bend_dir_body)},
                               {"start_mm", t.bends[a].start_mm}});
    jp["arm_line_dir"] = json::array();
    for (const auto& u : t.arm_line_dir) jp["arm_line_dir"].push_back(jv(u));
    j["particles"].push_back(std::move(jp));
    pcsv += fmt::format("{},{},{},{}", t.id, t.centre_vox.x(), t.centre_vox.y(), t.centre_vox.z());
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) pcsv += fmt::format(",{}", t.R(r, c));
    pcsv += ",1";
    for (double b : t.bend_deg) pcsv += fmt::format(",{}", b);
    pcsv += fmt::format(",{},{}\n", t.theta_sum_deg, t.flags);
  }
  j["pairs"] = json::array();
  const std::string head = "id_a,id_b,x,y,z,nx,ny,nz,arm_a,arm_b";
  std::string ccsv = head + "\n", ncsv = head + ",gap_vox\n";
  for (const auto& k : T.pairs) {
    j["pairs"].push_back({{"a", k.a},
                          {"b", k.b},
                          {"arm_a", k.arm_a},
                          {"arm_b", k.arm_b},
                          {"point_mm", jv(k.point_mm)},
                          {"point_vox", jv(k.point_vox)},
                          {"normal", jv(k.normal)},
                          {"gap_mm", k.gap_mm},
                          {"gap_vox", k.gap_vox},
                          {"contact", k.gap_mm <= 0}});
    const std::string line = fmt::format("{},{},{},{},{},{},{},{},{},{}", k.a, id_b_str(k.b), k.point_vox.x(), k.point_vox.y(),
                                         k.point_vox.z(), k.normal.x(), k.normal.y(), k.normal.z(), k.arm_a, k.arm_b);
    if (k.gap_mm <= 0) ccsv += line + "\n";
    ncsv += line + fmt::format(",{}\n", k.gap_vox);
  }
  write_atomic(dir / "truth.json", j.dump(1) + "\n");
  write_atomic(dir / "particles.csv", pcsv);
  write_atomic(dir / "contacts.csv", ccsv);
  write_atomic(dir / "near_pairs.csv", ncsv);
}

}  // namespace ct::synth
