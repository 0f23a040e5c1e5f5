// DEM benchmarks (never part of the test suite):
//   pour   — the paper's pour (Sec. IV.A) for a given α and count: particle-steps per CPU-second, wall time, peak
//            RSS, the time step report, and the packing fraction by both definitions (ct/dem/pour.hpp);
//   sweep  — restitution and Hertz overlap errors of the head-on sphere collision against the time-step fraction,
//            and the collision time against the modulus softening (the "error against run time" table).
// Usage: bench_dem pour L_mm n_target n_per_release [softening=1] [threads=1] [max_time_s=30] [seed=1] [skin_mm (0: d/2)]
//                  [steps_per_collision=50] [rayleigh_fraction=0.2]
//        bench_dem sweep
// Prints one JSON line per run (the figures quoted in bench/RESULTS.md).
#include <omp.h>
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <string>
#include <vector>

#include "ct/dem/pour.hpp"
#include "ct/dem/system.hpp"
#include "ct/dem/timestep.hpp"

using namespace ct::dem;

namespace {

// FNV-1a over the bytes of every body's state: equal hashes = bit-identical runs (speed work must keep it).
unsigned long long state_hash(const System& sys) {
  unsigned long long h = 1469598103934665603ull;
  auto mix = [&h](const double* p, int n) {
    const unsigned char* c = reinterpret_cast<const unsigned char*>(p);
    for (int k = 0; k < n * 8; ++k) h = (h ^ c[k]) * 1099511628211ull;
  };
  for (const Body& b : sys.bodies) {
    mix(b.x_m.data(), 3);
    mix(b.v_m_s.data(), 3);
    mix(b.q.coeffs().data(), 4);
    mix(b.L_body.data(), 3);
  }
  return h;
}

long peak_rss_kb() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return ru.ru_maxrss;
}

int run_pour(int argc, char** argv) {
  if (argc < 5) {
    std::fprintf(stderr, "usage: bench_dem pour L_mm n_target n_per_release [softening] [threads] [max_time_s] [seed]\n");
    return 2;
  }
  PourOptions o;
  const double L = std::atof(argv[2]);
  o.shape = L <= 3.0 ? ct::StarShape::sphere(9.5) : ct::StarShape::hexapod(3.0, L);
  if (L <= 3.0) o.material = Material::acrylic();
  o.n_target = std::atoi(argv[3]);
  o.n_per_release = std::atoi(argv[4]);
  o.time_step.modulus_softening = argc > 5 ? std::atof(argv[5]) : 1.0;
  const int threads = argc > 6 ? std::atoi(argv[6]) : 1;
  o.max_time_s = argc > 7 ? std::atof(argv[7]) : 30.0;
  o.seed = argc > 8 ? std::strtoull(argv[8], nullptr, 10) : 1;
  if (argc > 9 && std::atof(argv[9]) > 0) o.skin_m = std::atof(argv[9]) * 1e-3;
  if (argc > 10) o.time_step.steps_per_collision = std::atof(argv[10]);
  if (argc > 11) o.time_step.rayleigh_fraction = std::atof(argv[11]);
  omp_set_num_threads(threads);
  System sys;
  const PourResult r = pour(o, &sys);
  const PackingFraction pf = packing_fraction(sys, o.tube_radius_m);
  long long n_cand = 0, n_spring = 0;
  for (const CapsulePair& c : sys.capsule_pairs) ++n_cand, n_spring += c.touching;
  std::fprintf(stderr, "final: %zu particle pairs, %lld capsule candidates, %lld touching, %lld neighbour builds\n",
               sys.pairs.size(), n_cand, n_spring, static_cast<long long>(sys.stats.neighbor_builds));
  std::printf(
      "{\"bench\":\"pour\",\"alpha\":%.2f,\"steps_per_collision\":%g,\"n\":%d,\"per_release\":%d,\"softening\":%g,\"threads\":%d,"
      "\"dt_s\":%.4g,\"dt_over_T_R\":%.4f,\"dt_over_t_c\":%.4f,\"limited_by\":\"%s\",\"sim_time_s\":%.3f,"
      "\"steps\":%lld,\"particle_steps\":%lld,\"cpu_s\":%.2f,\"wall_s\":%.2f,\"particle_steps_per_cpu_s\":%.4g,"
      "\"settled\":%s,\"ke_per_particle_j\":%.3g,\"escaped\":%d,\"nan\":%s,\"max_overlap_over_d\":%.4f,"
      "\"phi_bulk\":%.4f,\"phi_to_top\":%.4f,\"height_mm\":%.2f,\"peak_rss_mb\":%.1f,\"state_hash\":\"%016llx\"}\n",
      L / (L <= 3.0 ? L : 3.0), o.time_step.steps_per_collision, r.n_inserted, o.n_per_release, o.time_step.modulus_softening, threads,
      r.time_step.dt_s, r.time_step.fraction_of_rayleigh, r.time_step.fraction_of_collision,
      r.time_step.limited_by.c_str(), r.time_s, static_cast<long long>(r.steps),
      static_cast<long long>(r.particle_steps), r.cpu_time_s, r.wall_time_s, r.particle_steps / r.cpu_time_s,
      r.settled ? "true" : "false", r.ke_per_particle_j, r.n_escaped, r.nan_found ? "true" : "false",
      r.max_overlap_m / (o.shape.d_mm * 1e-3), pf.bulk, pf.to_top, pf.height_m * 1e3, peak_rss_kb() / 1024.0, state_hash(sys));
  return 0;
}

// Head-on collision of two 9.5 mm acrylic spheres at 1 m/s with a given time step; returns e and δ_max/analytic.
void collide(double E_pa, double softening, double e_set, double dt_fraction_of_tc, double* e_out, double* ov_out,
             double* tc_out) {
  Material m = Material::acrylic();
  m.E_pa = E_pa;
  const double r = 4.75e-3, mass = m.rho_kg_m3 * 4.0 / 3.0 * M_PI * r * r * r;
  ct::StarShape sp = ct::StarShape::sphere(9.5);
  System sys;
  sys.gravity_m_s2.setZero();
  add_type(sys, make_particle_type(sp, m, mass, Eigen::Matrix3d::Identity() * 0.4 * mass * r * r), e_set, m, e_set,
           0.0, softening);
  const double E_eff = effective_modulus_pa(m, m) * softening;
  const double tc = hertz_collision_time_s(E_eff, 0.5 * r, 0.5 * mass, 1.0);
  sys.dt_s = dt_fraction_of_tc * tc;
  Body a, b;
  a.x_m = Eigen::Vector3d(-r - 1e-7, 0, 0);
  b.x_m = Eigen::Vector3d(r + 1e-7, 0, 0);
  a.v_m_s.x() = 0.5;
  b.v_m_s.x() = -0.5;
  add_body(sys, a);
  add_body(sys, b);
  double max_ov = 0;
  bool touched = false;
  for (int k = 0; k < 10000000; ++k) {
    advance(sys, 1);
    const double ov = 2 * r - (sys.bodies[1].x_m - sys.bodies[0].x_m).norm();
    max_ov = std::max(max_ov, ov);
    touched = touched || ov > 0;
    if (touched && ov < -1e-7) break;
  }
  *e_out = sys.bodies[1].v_m_s.x() - sys.bodies[0].v_m_s.x();
  *ov_out = max_ov / std::pow(15 * 0.5 * mass / (16 * E_eff * std::sqrt(0.5 * r)), 0.4);
  *tc_out = tc;
}

// Time per collision of fn(): CPU (std::clock) and wall (steady_clock) seconds, each the median over kBatches batches
// of kReps runs (the machine is shared: a median resists the other jobs' bursts).
struct CollisionTime {
  double cpu_s, wall_s;
};
template <class Fn>
CollisionTime time_per_collision(Fn fn) {
  constexpr int kBatches = 5, kReps = 40;
  std::vector<double> cpu, wall;
  for (int b = 0; b < kBatches; ++b) {
    const std::clock_t c0 = std::clock();
    const auto w0 = std::chrono::steady_clock::now();
    for (int rep = 0; rep < kReps; ++rep) fn();
    wall.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count() / kReps);
    cpu.push_back(static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC / kReps);
  }
  std::sort(cpu.begin(), cpu.end());
  std::sort(wall.begin(), wall.end());
  return {cpu[kBatches / 2], wall[kBatches / 2]};
}

int run_sweep() {
  damping_ratio_from_restitution(0.6);  // cached: the ζ(e) inversion and τ_c are not part of any row's time
  hertz_collision_time_s(1e9, 1e-3, 1e-3, 1.0);
  for (double f : {0.2, 0.1, 0.05, 0.02, 0.01}) {
    double e, ov, tc;
    const CollisionTime t = time_per_collision([&] { collide(3e9, 1.0, 0.6, f, &e, &ov, &tc); });
    double e1, ov1, tc1;
    collide(3e9, 1.0, 1.0, f, &e1, &ov1, &tc1);
    std::printf("{\"bench\":\"collision_dt\",\"dt_over_t_c\":%g,\"steps_per_collision\":%.0f,\"e_rel_err\":%.3e,"
                "\"undamped_overlap_rel_err\":%.3e,\"cpu_s\":%.3e,\"wall_s\":%.3e}\n",
                f, 1 / f, e / 0.6 - 1, ov1 - 1, t.cpu_s, t.wall_s);
  }
  // Softened modulus at the default dt = t_c/50 of the softened material: e and δ_max against the softened Hertz
  // solution (the integration error), and δ_max against the real modulus's (the model error, s^{-2/5}).
  for (double s : {1.0, 0.1, 0.01, 0.001}) {
    double e, ov, tc, e1, ov1, tc1;
    const CollisionTime t = time_per_collision([&] { collide(1.5e9, s, 0.6, 0.02, &e, &ov, &tc); });
    collide(1.5e9, s, 1.0, 0.02, &e1, &ov1, &tc1);
    std::printf("{\"bench\":\"collision_softening\",\"softening\":%g,\"t_c_s\":%.4g,\"e_rel_err\":%.3e,"
                "\"undamped_overlap_rel_err\":%.3e,\"overlap_vs_real_modulus\":%.4f,\"cpu_s\":%.3e,\"wall_s\":%.3e}\n",
                s, tc, e / 0.6 - 1, ov1 - 1, (1 + (ov1 - 1)) * std::pow(s, -0.4), t.cpu_s, t.wall_s);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string mode = argc > 1 ? argv[1] : "";
  if (mode == "pour") return run_pour(argc, argv);
  if (mode == "sweep") return run_sweep();
  std::fprintf(stderr, "usage: bench_dem pour|sweep ...\n");
  return 2;
}
