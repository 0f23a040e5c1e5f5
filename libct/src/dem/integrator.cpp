// The DEM system: types, force evaluation and the velocity-Verlet / NO_SQUISH step. Equations and the scheme are
// written once in ct/dem/system.hpp (integration), ct/dem/hertz_mindlin.hpp (contact law), ct/dem/walls.hpp.
#include <algorithm>
#include <cmath>
#include <string>

#include <omp.h>

#include "ct/dem/system.hpp"
#include "ct/error.hpp"
#include "ct/geometry/segment_distance.hpp"
#include "ct/units.hpp"

namespace ct::dem {

namespace {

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

// sin x and cos x; for |x| < 0.05 (every rotation sub-flow of a stable step) by their Taylor series to x^11 / x^12,
// whose truncation (< 1e-25 relative) is far below double rounding, at a third of a libm sincos.
inline void sin_cos(double x, double& s, double& c) {
  if (std::abs(x) < 0.05) {
    const double x2 = x * x;
    s = x *
        (1 + x2 * (-1.0 / 6 + x2 * (1.0 / 120 + x2 * (-1.0 / 5040 + x2 * (1.0 / 362880 + x2 * (-1.0 / 39916800))))));
    c = 1 + x2 * (-0.5 + x2 * (1.0 / 24 + x2 * (-1.0 / 720 +
                                                x2 * (1.0 / 40320 + x2 * (-1.0 / 3628800 + x2 * (1.0 / 479001600))))));
  } else {
    s = std::sin(x);
    c = std::cos(x);
  }
}

// Exact sub-flow of the free rotor about principal axis k over h (NO_SQUISH).
inline void rotate_about(Eigen::Quaterniond& q, Eigen::Vector3d& L, const Eigen::Vector3d& I, int k, double h) {
  const double phi = h * L[k] / I[k];
  double c, s;
  sin_cos(0.5 * phi, s, c);
  Eigen::Quaterniond dq(c, 0, 0, 0);
  dq.vec()[k] = s;
  q = q * dq;
  // L ← R_k(−φ) L, cos φ and sin φ from the half angle (one sincos per sub-flow)
  const int a = (k + 1) % 3, b = (k + 2) % 3;
  const double cp = (c - s) * (c + s), sp = 2.0 * s * c;
  const double La = L[a], Lb = L[b];
  L[a] = cp * La + sp * Lb;
  L[b] = -sp * La + cp * Lb;
}

// Runs body(i) for i in [0, n): in parallel (dynamic chunks) above kParallelMin items with more than one thread,
// plainly otherwise (an OpenMP region, even with if(false) or one thread, costs more than a few small items). body
// must not depend on the order.
template <class F>
void for_each_index(std::int64_t n, F&& body) {
  if (n > kParallelMin && omp_get_max_threads() > 1) {
#pragma omp parallel for schedule(dynamic, 8)
    for (std::int64_t i = 0; i < n; ++i) body(i);
  } else {
    for (std::int64_t i = 0; i < n; ++i) body(i);
  }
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

// Moves the tangential springs of touching capsule pairs from the old lists to the new ones: both pair lists are
// sorted by (i, j) and each pair's capsule pairs by (a, b), so one merge pass finds every match.
void carry_springs(const std::vector<PairRecord>& old_pairs, const std::vector<CapsulePair>& old_cps,
                   const std::vector<PairRecord>& new_pairs, std::vector<CapsulePair>& new_cps) {
  size_t o = 0;
  for (const PairRecord& np : new_pairs) {
    while (o < old_pairs.size() && (old_pairs[o].i < np.i || (old_pairs[o].i == np.i && old_pairs[o].j < np.j))) ++o;
    if (o == old_pairs.size()) return;
    if (old_pairs[o].i != np.i || old_pairs[o].j != np.j) continue;
    std::int64_t q = old_pairs[o].begin;
    for (std::int64_t k = np.begin; k < np.end && q < old_pairs[o].end; ++k) {
      CapsulePair& c = new_cps[k];
      while (q < old_pairs[o].end && (old_cps[q].a < c.a || (old_cps[q].a == c.a && old_cps[q].b < c.b))) ++q;
      if (q < old_pairs[o].end && old_cps[q].a == c.a && old_cps[q].b == c.b && old_cps[q].touching) {
        c.touching = true;
        c.xi_m = old_cps[q].xi_m;
      }
    }
  }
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
  const std::int64_t m = static_cast<std::int64_t>(np.size());
  // Axis gaps of every capsule pair of every particle pair (needs the lab segments of this step), then compaction.
  std::vector<std::int64_t> off(m + 1, 0);
  for (std::int64_t k = 0; k < m; ++k)
    off[k + 1] =
        off[k] + static_cast<std::int64_t>(sys.segs_lab[np[k].first].size() * sys.segs_lab[np[k].second].size());
  std::vector<double> gap(off[m]);  // axis distance − (r_a + r_b + skin)
  for_each_index(m, [&](std::int64_t k) {
    const auto& si = sys.segs_lab[np[k].first];
    const auto& sj = sys.segs_lab[np[k].second];
    const double lim = sys.types[sys.bodies[np[k].first].type].capsules.radius_m +
                       sys.types[sys.bodies[np[k].second].type].capsules.radius_m + sys.skin_m;
    std::int64_t f = off[k];
    for (size_t a = 0; a < si.size(); ++a)
      for (size_t b = 0; b < sj.size(); ++b, ++f)
        gap[f] = closest_points_segments(si[a].p0, si[a].p1, sj[b].p0, sj[b].p1).distance - lim;
  });
  std::vector<PairRecord> pairs;
  std::vector<CapsulePair> cps;
  for (std::int64_t k = 0; k < m; ++k) {
    PairRecord pr;
    pr.i = np[k].first;
    pr.j = np[k].second;
    pr.begin = static_cast<std::int64_t>(cps.size());
    const int nb = static_cast<int>(sys.segs_lab[pr.j].size());
    for (std::int64_t f = off[k]; f < off[k + 1]; ++f)
      if (gap[f] < 0) {
        CapsulePair c;
        c.a = static_cast<int>((f - off[k]) / nb);
        c.b = static_cast<int>((f - off[k]) % nb);
        c.clearance_m = gap[f] + sys.skin_m;
        cps.push_back(c);
      }
    pr.end = static_cast<std::int64_t>(cps.size());
    if (pr.end > pr.begin) pairs.push_back(pr);
  }
  carry_springs(sys.pairs, sys.capsule_pairs, pairs, cps);
  sys.pairs = std::move(pairs);
  sys.capsule_pairs = std::move(cps);
  // Per particle pair codes (CSR), increasing pair index.
  const std::int64_t npairs = static_cast<std::int64_t>(sys.pairs.size());
  sys.pairs_of_begin.assign(n + 1, 0);
  for (const PairRecord& pr : sys.pairs) ++sys.pairs_of_begin[pr.i + 1], ++sys.pairs_of_begin[pr.j + 1];
  for (std::int64_t i = 0; i < n; ++i) sys.pairs_of_begin[i + 1] += sys.pairs_of_begin[i];
  sys.pair_codes.resize(2 * npairs);
  std::vector<std::int64_t> fill(sys.pairs_of_begin.begin(), sys.pairs_of_begin.end() - 1);
  for (std::int64_t k = 0; k < npairs; ++k) {
    sys.pair_codes[fill[sys.pairs[k].i]++] = 2 * k;
    sys.pair_codes[fill[sys.pairs[k].j]++] = 2 * k + 1;
  }
  sys.x_at_build = x;
  sys.segs_at_build = sys.segs_lab;
  sys.disp_m.assign(n, 0.0);
  ++sys.stats.neighbor_builds;
}

// D_p (system.hpp) of every particle into sys.disp_m; true when the two largest sum to more than the skin (rebuild).
bool needs_rebuild(System& sys) {
  const size_t n = sys.bodies.size();
  if (sys.x_at_build.size() != n || sys.segs_at_build.size() != n) return true;
  sys.disp_m.resize(n);
  double d1 = 0, d2 = 0;  // the two largest
  for (size_t i = 0; i < n; ++i) {
    double d = (sys.bodies[i].x_m - sys.x_at_build[i]).squaredNorm();
    const auto& now = sys.segs_lab[i];
    const auto& then = sys.segs_at_build[i];
    if (now.size() != then.size()) return true;
    for (size_t c = 0; c < now.size(); ++c)
      d = std::max({d, (now[c].p0 - then[c].p0).squaredNorm(), (now[c].p1 - then[c].p1).squaredNorm()});
    d = std::sqrt(d);
    sys.disp_m[i] = d;
    if (d > d1) {
      d2 = d1;
      d1 = d;
    } else if (d > d2) {
      d2 = d;
    }
  }
  return d1 + d2 > sys.skin_m;
}

// A wall cannot touch any capsule end point of a particle whose centre is beyond its bounding radius from it.
bool wall_out_of_reach(const Wall& w, const Eigen::Vector3d& x, double rb) {
  const Eigen::Vector3d o = w.point_m + w.offset_m;
  if (w.kind == Wall::Kind::Plane) return (x - o).dot(w.normal) >= rb;
  return (x.head<2>() - o.head<2>()).norm() + rb <= w.radius_m;
}

// The half kick of the free walls (the piston): v_z += h (F_applied + F_particles,z) / m.
void kick_free_walls(System& sys, double h) {
  for (size_t w = 0; w < sys.walls.list.size(); ++w) {
    Wall& wall = sys.walls.list[w];
    if (!wall.free_z()) continue;
    const double fz = wall.applied_force_z_n + (w < sys.wall_force_n.size() ? sys.wall_force_n[w].z() : 0.0);
    wall.velocity_m_s = Eigen::Vector3d(0, 0, wall.velocity_m_s.z() + h * fz / wall.mass_kg);
  }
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
    CapsulePair* cps = sys.capsule_pairs.data();
    const Body& bi = sys.bodies[pr.i];
    const Body& bj = sys.bodies[pr.j];
    const ParticleType& ti = sys.types[bi.type];
    const ParticleType& tj = sys.types[bj.type];
    const double lim = ti.capsules.bounding_radius_m + tj.capsules.bounding_radius_m;
    if ((bi.x_m - bj.x_m).squaredNorm() >= lim * lim) {
      for (std::int64_t c = pr.begin; c < pr.end; ++c) cps[c].touching = false, cps[c].xi_m.setZero();
      return;
    }
    const ContactLaw& law = sys.laws[bi.type][bj.type];
    const double ri = ti.capsules.radius_m, rj = tj.capsules.radius_m;
    const double R = reff(ri, rj);
    const double m = ti.mass_kg * tj.mass_kg / (ti.mass_kg + tj.mass_kg);
    const auto& si = sys.segs_lab[pr.i];
    const auto& sj = sys.segs_lab[pr.j];
    // A capsule pair whose build clearance exceeds the two particles' displacements since cannot touch (exact; a
    // 1e-9 relative margin for rounding): its geometry is skipped.
    const double moved = sys.disp_m[pr.i] + sys.disp_m[pr.j] + 1e-9 * (ri + rj);
    for (std::int64_t c = pr.begin; c < pr.end; ++c) {
      CapsulePair& cp = cps[c];
      if (cp.clearance_m > moved) {
        cp.touching = false;
        cp.xi_m.setZero();
        continue;
      }
      const CapsuleContact cc = capsule_contact(si[cp.a], ri, sj[cp.b], rj);
      if (!cc.touching) {
        cp.touching = false;
        cp.xi_m.setZero();
        continue;
      }
      if (!cp.touching) cp.xi_m.setZero();
      const Eigen::Vector3d ra = cc.point - bi.x_m, rbv = cc.point - bj.x_m;
      const Eigen::Vector3d vrel = (bi.v_m_s + omega[pr.i].cross(ra)) - (bj.v_m_s + omega[pr.j].cross(rbv));
      const ContactForce f = hertz_mindlin_force(law, R, m, cc.overlap, cc.normal, vrel, cp.xi_m, dt);
      cp.touching = true;
      pr.f_i += f.force_on_a;
      pr.t_i += ra.cross(f.force_on_a);
      pr.t_j -= rbv.cross(f.force_on_a);
      pr.max_overlap_m = std::max(pr.max_overlap_m, cc.overlap);
    }
  });
  // 2. Per particle: gravity, walls, then the pair contributions in increasing pair index.
  sys.force_n.resize(n);
  sys.torque_nm.resize(n);
  sys.wall_max_overlap_m.assign(n, 0.0);
  const int n_walls = static_cast<int>(sys.walls.list.size());
  sys.wall_force_of_n.assign(n * n_walls, Eigen::Vector3d::Zero());
  for_each_index(n, [&](std::int64_t i) {
    const Body& bi = sys.bodies[i];
    const ParticleType& ti = sys.types[bi.type];
    Eigen::Vector3d F = ti.mass_kg * sys.gravity_m_s2, T = Eigen::Vector3d::Zero();
    const double r = ti.capsules.radius_m;
    std::vector<WallSpring>& springs = sys.wall_springs[i];
    thread_local std::vector<WallSpring> next;  // scratch (no allocation per step once grown)
    next.clear();
    size_t old_k = 0;
    const size_t n_old = springs.size();
    const auto& segs = sys.segs_lab[i];
    for (int w = 0; w < n_walls; ++w) {
      const Wall& wall = sys.walls.list[w];
      if (wall_out_of_reach(wall, bi.x_m, ti.capsules.bounding_radius_m)) continue;
      for (int c = 0; c < static_cast<int>(segs.size()); ++c) {
        const bool point = (segs[c].p1 - segs[c].p0).squaredNorm() == 0.0;
        for (int e = 0; e < (point ? 1 : 2); ++e) {
          const WallHit h = wall_contact(wall, e == 0 ? segs[c].p0 : segs[c].p1, r);
          if (!h.touching) continue;
          auto before = [&](const WallSpring& s) {
            return s.wall < w || (s.wall == w && (s.capsule < c || (s.capsule == c && s.end < e)));
          };
          while (old_k < n_old && before(springs[old_k])) ++old_k;
          Eigen::Vector3d xi = Eigen::Vector3d::Zero();
          if (old_k < n_old && springs[old_k].wall == w && springs[old_k].capsule == c && springs[old_k].end == e)
            xi = springs[old_k].xi_m;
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
          sys.wall_force_of_n[i * n_walls + w] -= f.force_on_a;
          sys.wall_max_overlap_m[i] = std::max(sys.wall_max_overlap_m[i], h.overlap_m);
          if (law.mu > 0) next.push_back({w, c, e, xi});
        }
      }
    }
    springs.assign(next.begin(), next.end());
    for (std::int64_t q = sys.pairs_of_begin[i]; q < sys.pairs_of_begin[i + 1]; ++q) {
      const std::int64_t code = sys.pair_codes[q];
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
  sys.wall_force_n.assign(n_walls, Eigen::Vector3d::Zero());
  for (std::int64_t i = 0; i < n; ++i)
    for (int w = 0; w < n_walls; ++w) sys.wall_force_n[w] += sys.wall_force_of_n[i * n_walls + w];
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
    kick_free_walls(sys, h);
    for (Wall& w : sys.walls.list) w.offset_m += dt * w.velocity_m_s;
    sys.time_s += dt;
    compute_forces(sys);
    kick_free_walls(sys, h);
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
    for (std::int64_t k = pr.begin; k < pr.end; ++k) {
      const CapsulePair& s = sys.capsule_pairs[k];
      if (!s.touching) continue;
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
