// The DEM system: types, force evaluation and the velocity-Verlet / NO_SQUISH step. Equations and the scheme are
// written once in ct/dem/system.hpp (integration), ct/dem/hertz_mindlin.hpp (contact law), ct/dem/walls.hpp.
#include <algorithm>
#include <cmath>
#include <string>
#include <unordered_map>

#include "ct/dem/system.hpp"
#include "ct/error.hpp"
#include "ct/geometry/segment_distance.hpp"

namespace ct::dem {

namespace {

constexpr double kMm = 1e-3;
// At or below this many items a loop runs serially: the OpenMP fork costs more than the work (results do not depend on it).
constexpr std::int64_t kParallelMin = 64;

ParticleType finish_type(const StarShape& shape, const Material& material, double mass_kg,
                         const Eigen::Matrix3d& I_body) {
  if (!(mass_kg > 0) || !I_body.allFinite())
    throw ParameterError("make_particle_type: mass must be > 0 and the inertia finite, found mass_kg=" +
                         std::to_string(mass_kg));
  ParticleType t;
  t.shape = shape;
  t.capsules = body_capsules_m(shape);
  t.material = material;
  t.mass_kg = mass_kg;
  const double scale = I_body.cwiseAbs().maxCoeff();
  const Eigen::Matrix3d off = I_body - Eigen::Matrix3d(I_body.diagonal().asDiagonal());
  if (off.cwiseAbs().maxCoeff() <= 1e-12 * scale) {
    t.principal_axes.setIdentity();
    t.inertia_kg_m2 = I_body.diagonal();
  } else {
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(0.5 * (I_body + I_body.transpose()));
    t.principal_axes = es.eigenvectors();
    if (t.principal_axes.determinant() < 0) t.principal_axes.col(2) *= -1;
    t.inertia_kg_m2 = es.eigenvalues();
  }
  if (!(t.inertia_kg_m2.minCoeff() > 0))
    throw ParameterError("make_particle_type: principal moments must be > 0");
  return t;
}

// Exact sub-flow of the free rotor about principal axis k over h (NO_SQUISH).
inline void rotate_about(Eigen::Quaterniond& q, Eigen::Vector3d& L, const Eigen::Vector3d& I, int k, double h) {
  const double phi = h * L[k] / I[k];
  const double c = std::cos(0.5 * phi), s = std::sin(0.5 * phi);
  Eigen::Quaterniond dq(c, 0, 0, 0);
  dq.vec()[k] = s;
  q = q * dq;
  // L ← R_k(−φ) L
  const int a = (k + 1) % 3, b = (k + 2) % 3;
  const double cp = std::cos(phi), sp = std::sin(phi);
  const double La = L[a], Lb = L[b];
  L[a] = cp * La + sp * Lb;
  L[b] = -sp * La + cp * Lb;
}

// Runs body(i) for i in [0, n): in parallel (dynamic chunks) above kParallelMin items, plainly otherwise (an OpenMP
// region, even with if(false), costs more than a few small items). body must not depend on the order.
template <class F>
void for_each_index(std::int64_t n, F&& body) {
  if (n > kParallelMin) {
#pragma omp parallel for schedule(dynamic, 8)
    for (std::int64_t i = 0; i < n; ++i) body(i);
  } else {
    for (std::int64_t i = 0; i < n; ++i) body(i);
  }
}

inline std::uint64_t pair_key(std::int64_t i, std::int64_t j) {
  return (static_cast<std::uint64_t>(i) << 32) ^ static_cast<std::uint64_t>(j);
}

void update_lab_segments(System& sys) {
  const std::int64_t n = static_cast<std::int64_t>(sys.bodies.size());
  sys.segs_lab.resize(n);
  for_each_index(n, [&](std::int64_t i) {
    const Body& b = sys.bodies[i];
    const ParticleType& t = sys.types[b.type];
    const Eigen::Matrix3d R = b.q.toRotationMatrix() * t.principal_axes.transpose();
    auto& segs = sys.segs_lab[i];
    segs.resize(t.capsules.axes_m.size());
    for (size_t c = 0; c < segs.size(); ++c) {
      segs[c].p0 = b.x_m + R * t.capsules.axes_m[c].p0;
      segs[c].p1 = b.x_m + R * t.capsules.axes_m[c].p1;
    }
  });
}

void rebuild_neighbors(System& sys) {
  const std::int64_t n = static_cast<std::int64_t>(sys.bodies.size());
  std::vector<Eigen::Vector3d> x(n);
  std::vector<double> rb(n);
  for (std::int64_t i = 0; i < n; ++i) {
    x[i] = sys.bodies[i].x_m;
    rb[i] = sys.types[sys.bodies[i].type].capsules.bounding_radius_m;
  }
  const auto np = neighbor_pairs(x, rb, sys.skin_m);
  std::unordered_map<std::uint64_t, std::int64_t> old;
  old.reserve(sys.pairs.size() * 2);
  for (std::int64_t k = 0; k < static_cast<std::int64_t>(sys.pairs.size()); ++k)
    if (!sys.pairs[k].springs.empty()) old.emplace(pair_key(sys.pairs[k].i, sys.pairs[k].j), k);
  std::vector<PairRecord> fresh(np.size());
  for (size_t k = 0; k < np.size(); ++k) {
    fresh[k].i = np[k].first;
    fresh[k].j = np[k].second;
    auto it = old.find(pair_key(np[k].first, np[k].second));
    if (it != old.end()) fresh[k].springs = std::move(sys.pairs[it->second].springs);
  }
  // Capsule-pair candidates (needs the lab segments of this step).
  for_each_index(static_cast<std::int64_t>(fresh.size()), [&](std::int64_t k) {
    PairRecord& pr = fresh[k];
    const auto& si = sys.segs_lab[pr.i];
    const auto& sj = sys.segs_lab[pr.j];
    const double lim = sys.types[sys.bodies[pr.i].type].capsules.radius_m +
                       sys.types[sys.bodies[pr.j].type].capsules.radius_m + sys.skin_m;
    pr.candidates.clear();
    for (int a = 0; a < static_cast<int>(si.size()); ++a)
      for (int b = 0; b < static_cast<int>(sj.size()); ++b)
        if (closest_points_segments(si[a].p0, si[a].p1, sj[b].p0, sj[b].p1).distance < lim) pr.candidates.emplace_back(a, b);
  });
  sys.pairs = std::move(fresh);
  sys.pairs_of.assign(n, {});
  for (std::int64_t k = 0; k < static_cast<std::int64_t>(sys.pairs.size()); ++k) {
    sys.pairs_of[sys.pairs[k].i].push_back(2 * k);
    sys.pairs_of[sys.pairs[k].j].push_back(2 * k + 1);
  }
  sys.x_at_build = x;
  sys.segs_at_build = sys.segs_lab;
  ++sys.stats.neighbor_builds;
}

bool needs_rebuild(const System& sys) {
  if (sys.x_at_build.size() != sys.bodies.size() || sys.segs_at_build.size() != sys.bodies.size()) return true;
  const double lim2 = 0.25 * sys.skin_m * sys.skin_m;
  for (size_t i = 0; i < sys.bodies.size(); ++i) {
    if ((sys.bodies[i].x_m - sys.x_at_build[i]).squaredNorm() > lim2) return true;
    const auto& now = sys.segs_lab[i];
    const auto& then = sys.segs_at_build[i];
    if (now.size() != then.size()) return true;
    for (size_t c = 0; c < now.size(); ++c)
      if ((now[c].p0 - then[c].p0).squaredNorm() > lim2 || (now[c].p1 - then[c].p1).squaredNorm() > lim2) return true;
  }
  return false;
}

inline double reff(double ra, double rb) { return ra * rb / (ra + rb); }

}  // namespace

ParticleType make_particle_type(const StarShape& shape, const Material& material) {
  const double V_m3 = volume_mm3(shape) * kMm * kMm * kMm;
  const Eigen::Matrix3d I = inertia_unit_density_mm5(shape) * std::pow(kMm, 5) * material.rho_kg_m3;
  return finish_type(shape, material, V_m3 * material.rho_kg_m3, I);
}

ParticleType make_particle_type(const StarShape& shape, const Material& material, double mass_kg,
                                const Eigen::Matrix3d& inertia_body_kg_m2) {
  return finish_type(shape, material, mass_kg, inertia_body_kg_m2);
}

int add_type(System& sys, const ParticleType& t, double restitution, const Material& wall_material,
             double wall_restitution, double wall_mu, double modulus_softening) {
  sys.types.push_back(t);
  const int nt = static_cast<int>(sys.types.size());
  sys.laws.resize(nt);
  for (auto& row : sys.laws) row.resize(nt);
  for (int a = 0; a < nt; ++a) {
    const Material& ma = sys.types[a].material;
    const Material& mb = t.material;
    const ContactLaw law = make_contact_law(ma, mb, restitution, std::min(ma.mu, mb.mu), modulus_softening);
    sys.laws[a][nt - 1] = law;
    sys.laws[nt - 1][a] = law;
  }
  sys.wall_laws.push_back(make_contact_law(t.material, wall_material, wall_restitution, wall_mu, modulus_softening));
  sys.forces_valid = false;
  return nt - 1;
}

void add_body(System& sys, const Body& b) {
  if (b.type < 0 || b.type >= static_cast<int>(sys.types.size()))
    throw ParameterError("add_body: type " + std::to_string(b.type) + " not defined (have " +
                         std::to_string(sys.types.size()) + ")");
  if (!b.x_m.allFinite() || !b.v_m_s.allFinite()) throw ParameterError("add_body: non-finite position or velocity");
  Body c = b;
  c.q.normalize();
  sys.bodies.push_back(c);
  sys.wall_springs.emplace_back();
  sys.x_at_build.clear();  // force a neighbour rebuild
  sys.forces_valid = false;
}

Eigen::Matrix3d pose_rotation(const System& sys, const Body& b) {
  return b.q.toRotationMatrix() * sys.types[b.type].principal_axes.transpose();
}

Eigen::Vector3d angular_velocity_lab(const System& sys, const Body& b) {
  const Eigen::Vector3d& I = sys.types[b.type].inertia_kg_m2;
  return b.q * Eigen::Vector3d(b.L_body.cwiseQuotient(I));
}

void compute_forces(System& sys) {
  const std::int64_t n = static_cast<std::int64_t>(sys.bodies.size());
  update_lab_segments(sys);
  if (needs_rebuild(sys)) rebuild_neighbors(sys);
  std::vector<Eigen::Vector3d>& omega = sys.omega_lab;
  omega.resize(n);
  for (std::int64_t i = 0; i < n; ++i) omega[i] = angular_velocity_lab(sys, sys.bodies[i]);
  const double dt = sys.dt_s;
  const std::int64_t np = static_cast<std::int64_t>(sys.pairs.size());
  // 1. Pair forces into the per-pair records.
  for_each_index(np, [&](std::int64_t k) {
    PairRecord& pr = sys.pairs[k];
    pr.max_overlap_m = 0.0;
    pr.f_i.setZero();
    pr.t_i.setZero();
    pr.t_j.setZero();
    const Body& bi = sys.bodies[pr.i];
    const Body& bj = sys.bodies[pr.j];
    const ParticleType& ti = sys.types[bi.type];
    const ParticleType& tj = sys.types[bj.type];
    const double lim = ti.capsules.bounding_radius_m + tj.capsules.bounding_radius_m;
    if ((bi.x_m - bj.x_m).squaredNorm() >= lim * lim) {
      pr.springs.clear();
      return;
    }
    const ContactLaw& law = sys.laws[bi.type][bj.type];
    const double ri = ti.capsules.radius_m, rj = tj.capsules.radius_m;
    const double R = reff(ri, rj);
    const double m = ti.mass_kg * tj.mass_kg / (ti.mass_kg + tj.mass_kg);
    std::vector<SpringRecord> next;
    const auto& si = sys.segs_lab[pr.i];
    const auto& sj = sys.segs_lab[pr.j];
    size_t old_k = 0;
    for (const auto& [a, b] : pr.candidates) {
        const CapsuleContact cc = capsule_contact(si[a], ri, sj[b], rj);
        // Advance the cursor in the (a, b)-sorted old springs.
        while (old_k < pr.springs.size() &&
               (pr.springs[old_k].a < a || (pr.springs[old_k].a == a && pr.springs[old_k].b < b)))
          ++old_k;
        if (!cc.touching) continue;
        Eigen::Vector3d xi = Eigen::Vector3d::Zero();
        if (old_k < pr.springs.size() && pr.springs[old_k].a == a && pr.springs[old_k].b == b)
          xi = pr.springs[old_k].xi_m;
        const Eigen::Vector3d ra = cc.point - bi.x_m, rbv = cc.point - bj.x_m;
        const Eigen::Vector3d vrel = (bi.v_m_s + omega[pr.i].cross(ra)) - (bj.v_m_s + omega[pr.j].cross(rbv));
        const ContactForce f = hertz_mindlin_force(law, R, m, cc.overlap, cc.normal, vrel, xi, dt);
        pr.f_i += f.force_on_a;
        pr.t_i += ra.cross(f.force_on_a);
        pr.t_j -= rbv.cross(f.force_on_a);
        pr.max_overlap_m = std::max(pr.max_overlap_m, cc.overlap);
        next.push_back({a, b, xi});
      }
    pr.springs = std::move(next);
  });
  // 2. Per particle: gravity, walls, then the pair contributions in increasing pair index.
  sys.force_n.resize(n);
  sys.torque_nm.resize(n);
  sys.wall_max_overlap_m.assign(n, 0.0);
  for_each_index(n, [&](std::int64_t i) {
    const Body& bi = sys.bodies[i];
    const ParticleType& ti = sys.types[bi.type];
    Eigen::Vector3d F = ti.mass_kg * sys.gravity_m_s2, T = Eigen::Vector3d::Zero();
    const double r = ti.capsules.radius_m;
    std::vector<WallSpring>& old = sys.wall_springs[i];
    std::vector<WallSpring> next;
    const auto& segs = sys.segs_lab[i];
    for (int w = 0; w < static_cast<int>(sys.walls.list.size()); ++w) {
      const Wall& wall = sys.walls.list[w];
      for (int c = 0; c < static_cast<int>(segs.size()); ++c) {
        const bool point = (segs[c].p1 - segs[c].p0).squaredNorm() == 0.0;
        for (int e = 0; e < (point ? 1 : 2); ++e) {
          const WallHit h = wall_contact(wall, e == 0 ? segs[c].p0 : segs[c].p1, r);
          if (!h.touching) continue;
          Eigen::Vector3d xi = Eigen::Vector3d::Zero();
          for (const WallSpring& s : old)
            if (s.wall == w && s.capsule == c && s.end == e) xi = s.xi_m;
          ContactLaw law = sys.wall_laws[bi.type];
          if (wall.frictionless) law.mu = 0.0;
          if (wall.linear) {
            law.linear = true;
            law.k_lin_n_m = wall.k_lin_n_m;
            law.mu = 0.0;
          }
          const Eigen::Vector3d ra = h.point_m - bi.x_m;
          const Eigen::Vector3d vrel = bi.v_m_s + omega[i].cross(ra) - wall.velocity_m_s;
          const ContactForce f = hertz_mindlin_force(law, r, ti.mass_kg, h.overlap_m, h.normal, vrel, xi, dt);
          F += f.force_on_a;
          T += ra.cross(f.force_on_a);
          sys.wall_max_overlap_m[i] = std::max(sys.wall_max_overlap_m[i], h.overlap_m);
          if (law.mu > 0) next.push_back({w, c, e, xi});
        }
      }
    }
    old = std::move(next);
    for (std::int64_t code : sys.pairs_of[i]) {
      const PairRecord& pr = sys.pairs[code >> 1];
      if ((code & 1) == 0) {
        F += pr.f_i;
        T += pr.t_i;
      } else {
        F -= pr.f_i;
        T += pr.t_j;
      }
    }
    sys.force_n[i] = F;
    sys.torque_nm[i] = T;
  });
  double max_ov = sys.stats.max_overlap_m;
  for (const PairRecord& pr : sys.pairs) max_ov = std::max(max_ov, pr.max_overlap_m);
  for (double v : sys.wall_max_overlap_m) max_ov = std::max(max_ov, v);
  sys.stats.max_overlap_m = max_ov;
  sys.forces_valid = true;
}

void advance(System& sys, std::int64_t n_steps) {
  if (!(sys.dt_s > 0)) throw ParameterError("advance: dt_s must be > 0, found " + std::to_string(sys.dt_s));
  const std::int64_t n = static_cast<std::int64_t>(sys.bodies.size());
  if (!sys.forces_valid) compute_forces(sys);
  const double dt = sys.dt_s, h = 0.5 * dt;
  for (std::int64_t step = 0; step < n_steps; ++step) {
    for_each_index(n, [&](std::int64_t i) {
      Body& b = sys.bodies[i];
      const ParticleType& t = sys.types[b.type];
      b.v_m_s += (h / t.mass_kg) * sys.force_n[i];
      b.L_body += h * (b.q.conjugate() * sys.torque_nm[i]);
      b.x_m += dt * b.v_m_s;
      const Eigen::Vector3d& I = t.inertia_kg_m2;
      rotate_about(b.q, b.L_body, I, 2, h);
      rotate_about(b.q, b.L_body, I, 1, h);
      rotate_about(b.q, b.L_body, I, 0, dt);
      rotate_about(b.q, b.L_body, I, 1, h);
      rotate_about(b.q, b.L_body, I, 2, h);
      b.q.normalize();
    });
    for (Wall& w : sys.walls.list) w.offset_m += dt * w.velocity_m_s;
    sys.time_s += dt;
    compute_forces(sys);
    for_each_index(n, [&](std::int64_t i) {
      Body& b = sys.bodies[i];
      const ParticleType& t = sys.types[b.type];
      b.v_m_s += (h / t.mass_kg) * sys.force_n[i];
      b.L_body += h * (b.q.conjugate() * sys.torque_nm[i]);
    });
    ++sys.stats.steps;
  }
}

double kinetic_energy_j(const System& sys) {
  double e = 0;
  for (const Body& b : sys.bodies) {
    const ParticleType& t = sys.types[b.type];
    e += 0.5 * t.mass_kg * b.v_m_s.squaredNorm();
    e += 0.5 * b.L_body.cwiseProduct(b.L_body).cwiseQuotient(t.inertia_kg_m2).sum();
  }
  return e;
}

double potential_energy_j(const System& sys) {
  double e = 0;
  const std::int64_t n = static_cast<std::int64_t>(sys.bodies.size());
  std::vector<std::vector<Segment>> segs(n);
  for (std::int64_t i = 0; i < n; ++i) {
    const Body& b = sys.bodies[i];
    const ParticleType& t = sys.types[b.type];
    e -= t.mass_kg * sys.gravity_m_s2.dot(b.x_m);
    const Eigen::Matrix3d R = pose_rotation(sys, b);
    for (const Segment& s : t.capsules.axes_m) segs[i].push_back({b.x_m + R * s.p0, b.x_m + R * s.p1});
    const double r = t.capsules.radius_m;
    for (const Wall& w : sys.walls.list) {
      ContactLaw law = sys.wall_laws[b.type];
      if (w.linear) law.linear = true, law.k_lin_n_m = w.k_lin_n_m;
      for (const Segment& s : segs[i]) {
        const bool point = (s.p1 - s.p0).squaredNorm() == 0.0;
        for (int k = 0; k < (point ? 1 : 2); ++k) {
          const WallHit h = wall_contact(w, k == 0 ? s.p0 : s.p1, r);
          if (h.touching) e += hertz_normal_energy_j(law, r, h.overlap_m);
        }
      }
    }
  }
  for (std::int64_t i = 0; i < n; ++i)
    for (std::int64_t j = i + 1; j < n; ++j) {
      const ParticleType& ti = sys.types[sys.bodies[i].type];
      const ParticleType& tj = sys.types[sys.bodies[j].type];
      const double ri = ti.capsules.radius_m, rj = tj.capsules.radius_m;
      for (const Segment& a : segs[i])
        for (const Segment& b : segs[j]) {
          const CapsuleContact cc = capsule_contact(a, ri, b, rj);
          if (cc.touching) e += hertz_normal_energy_j(sys.laws[sys.bodies[i].type][sys.bodies[j].type], reff(ri, rj), cc.overlap);
        }
    }
  return e;
}

std::vector<ContactRecord> contacts(const System& sys) {
  std::vector<ContactRecord> out;
  const std::int64_t n = static_cast<std::int64_t>(sys.bodies.size());
  if (sys.segs_lab.size() != static_cast<size_t>(n)) return out;
  // Recompute the geometry of the last evaluation; the forces are re-evaluated without advancing the springs.
  for (const PairRecord& pr : sys.pairs) {
    const Body& bi = sys.bodies[pr.i];
    const Body& bj = sys.bodies[pr.j];
    const ParticleType& ti = sys.types[bi.type];
    const ParticleType& tj = sys.types[bj.type];
    const double ri = ti.capsules.radius_m, rj = tj.capsules.radius_m;
    const ContactLaw& law = sys.laws[bi.type][bj.type];
    const Eigen::Vector3d wi = angular_velocity_lab(sys, bi), wj = angular_velocity_lab(sys, bj);
    const double m = ti.mass_kg * tj.mass_kg / (ti.mass_kg + tj.mass_kg);
    for (const SpringRecord& s : pr.springs) {
      const CapsuleContact cc = capsule_contact(sys.segs_lab[pr.i][s.a], ri, sys.segs_lab[pr.j][s.b], rj);
      if (!cc.touching) continue;
      ContactRecord r;
      r.i = pr.i, r.j = pr.j, r.capsule_i = s.a, r.capsule_j = s.b;
      r.point_m = cc.point, r.normal = cc.normal, r.overlap_m = cc.overlap;
      r.s_i = cc.s, r.s_j = cc.t;
      const Eigen::Vector3d vrel = (bi.v_m_s + wi.cross(cc.point - bi.x_m)) - (bj.v_m_s + wj.cross(cc.point - bj.x_m));
      Eigen::Vector3d xi = s.xi_m;
      // The stored spring already includes this step's increment: evaluate with dt = 0.
      r.force_on_i_n = hertz_mindlin_force(law, reff(ri, rj), m, cc.overlap, cc.normal, vrel, xi, 0.0).force_on_a;
      out.push_back(r);
    }
  }
  for (std::int64_t i = 0; i < n; ++i) {
    const Body& b = sys.bodies[i];
    const ParticleType& t = sys.types[b.type];
    const double r = t.capsules.radius_m;
    const Eigen::Vector3d wi = angular_velocity_lab(sys, b);
    for (int w = 0; w < static_cast<int>(sys.walls.list.size()); ++w) {
      const Wall& wall = sys.walls.list[w];
      ContactLaw law = sys.wall_laws[b.type];
      if (wall.frictionless) law.mu = 0.0;
      if (wall.linear) law.linear = true, law.k_lin_n_m = wall.k_lin_n_m, law.mu = 0.0;
      const auto& segs = sys.segs_lab[i];
      for (int c = 0; c < static_cast<int>(segs.size()); ++c) {
        const bool point = (segs[c].p1 - segs[c].p0).squaredNorm() == 0.0;
        for (int e = 0; e < (point ? 1 : 2); ++e) {
          const WallHit h = wall_contact(wall, e == 0 ? segs[c].p0 : segs[c].p1, r);
          if (!h.touching) continue;
          Eigen::Vector3d xi = Eigen::Vector3d::Zero();
          for (const WallSpring& s : sys.wall_springs[i])
            if (s.wall == w && s.capsule == c && s.end == e) xi = s.xi_m;
          const Eigen::Vector3d vrel = b.v_m_s + wi.cross(h.point_m - b.x_m) - wall.velocity_m_s;
          ContactRecord rec;
          rec.i = i, rec.j = -1 - w, rec.capsule_i = c, rec.capsule_j = e;
          rec.point_m = h.point_m, rec.normal = h.normal, rec.overlap_m = h.overlap_m;
          rec.s_i = e;
          rec.force_on_i_n = hertz_mindlin_force(law, r, t.mass_kg, h.overlap_m, h.normal, vrel, xi, 0.0).force_on_a;
          out.push_back(rec);
        }
      }
    }
  }
  return out;
}

}  // namespace ct::dem
