// Connected components: voxels per second and peak bytes per voxel of ct::label / ct::label_runs, side by side with
// scipy.ndimage.label (bench/peer_label.py) on the same synthetic hexapod mask, in the same run, at 256³ and 512³.
//
//   bench_label                       full run: writes the masks as .npy; times ours and scipy's interleaved call by
//                                     call (medians, ratio per pair); Google Benchmark for the two reference rows;
//                                     then the peak RSS of every function in a process of its own; prints tables
//   bench_label --sizes 256 --reps 3  smaller run; also --python PATH, --peer PATH/peer_label.py, --dir DIR, --no-rss
//   bench_label --child FUNC CONN MASK.npy   (internal) one call of FUNC in this process, prints its RSS
//   bench_label --write-npy N FILE    just write the N³ mask
// Like ct, it runs with OMP_WAIT_POLICY=PASSIVE unless the environment sets another policy.
//
// The mask: hexapod cores — three orthogonal cylinders of diameter 8 voxels and length 40 (flat ends), about what an
// erosion by d/3 leaves of a 24-voxel arm — at random poses, 12 % foreground, deterministic (seed 7). A candidate that
// would touch an earlier particle (26-neighbourhood) is redrawn up to 50 times, then kept anyway, so most particles
// are separate components and some form small clusters, as in an eroded scan (--d, --L, --fill, --tries change it).
//
// Besides label (uint32 volume out, what scipy returns) and label_runs (runs + stats, what the 1500³ chain keeps),
// two reference rows: painting the runs into an already-touched volume (the painting itself), and allocating +
// zeroing a fresh 4-byte-per-voxel volume (the floor of any fresh label-volume output, scipy's included: first
// touch of fresh memory is slow on this VM).
#include <benchmark/benchmark.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Dense>
#include <fmt/core.h>
#include <omp.h>

#include "bench_common.hpp"
#include "ct/label.hpp"

namespace fs = std::filesystem;
using ct::index_t;

namespace {

// ---- the mask --------------------------------------------------------------------------------------------------

// The x-interval [lo, hi] (voxel indices, clipped to [0, n)) of row (z, y) inside the cylinder of axis unit vector a,
// centre c, half-length h and radius r; empty when lo > hi.
std::pair<index_t, index_t> cylinder_row(const Eigen::Vector3d& c, const Eigen::Vector3d& a, double h, double r,
                                         double y, double z, index_t n) {
  const double py = y - c.y(), pz = z - c.z();
  const double s0 = py * a.y() + pz * a.z();  // axial coordinate at u = x − c.x = 0
  double lo = -1e300, hi = 1e300;
  // radial² = u²(1 − a.x²) − 2u·a.x·s0 + (py² + pz² − s0²) <= r²
  const double A = 1.0 - a.x() * a.x(), B = -2.0 * a.x() * s0, C = py * py + pz * pz - s0 * s0 - r * r;
  if (A < 1e-12) {
    if (C > 0) return {1, 0};
  } else {
    const double disc = B * B - 4 * A * C;
    if (disc < 0) return {1, 0};
    lo = (-B - std::sqrt(disc)) / (2 * A);
    hi = (-B + std::sqrt(disc)) / (2 * A);
  }
  // |u·a.x + s0| <= h
  if (std::abs(a.x()) < 1e-12) {
    if (std::abs(s0) > h) return {1, 0};
  } else {
    double u0 = (-h - s0) / a.x(), u1 = (h - s0) / a.x();
    if (u0 > u1) std::swap(u0, u1);
    lo = std::max(lo, u0);
    hi = std::min(hi, u1);
  }
  const double x0 = std::ceil(c.x() + lo), x1 = std::floor(c.x() + hi);
  return {index_t(std::max(0.0, x0)), index_t(std::min(double(n - 1), x1))};
}

struct MaskParams {
  double d_vox = 8.0, L_vox = 40.0, fill = 0.12;
  int max_tries = 50;
  std::uint64_t seed = 7;
};

ct::Mask hexapod_core_mask(index_t n, const MaskParams& p = {}) {
  const double d_vox = p.d_vox, L_vox = p.L_vox, fill = p.fill;
  const int max_tries = p.max_tries;
  const std::uint64_t seed = p.seed;
  ct::Mask m(ct::Shape{n, n, n});
  std::mt19937_64 rng(seed);
  auto u = [&] { return double(rng() >> 11) * 0x1.0p-53; };  // [0, 1), the same on every platform
  const double r = 0.5 * d_vox, h = 0.5 * L_vox;
  const index_t target = index_t(fill * double(m.size()));
  index_t filled = 0;
  struct Span {
    index_t i, j, k0, k1;  // row (i, j), x in [k0, k1]
  };
  std::vector<Span> cand;
  while (filled < target) {
    for (int tries = 0;; ++tries) {
      const Eigen::Vector3d c(u() * double(n), u() * double(n), u() * double(n));
      Eigen::Quaterniond q(u() - 0.5, u() - 0.5, u() - 0.5, u() - 0.5);
      q.normalize();
      const Eigen::Matrix3d R = q.toRotationMatrix();
      cand.clear();
      for (int a = 0; a < 3; ++a) {  // rows of each arm's bounding box
        const Eigen::Vector3d ax = R.col(a);
        const double ez = h * std::abs(ax.z()) + r * std::sqrt(std::max(0.0, 1 - ax.z() * ax.z())) + 1;
        const double ey = h * std::abs(ax.y()) + r * std::sqrt(std::max(0.0, 1 - ax.y() * ax.y())) + 1;
        const index_t i0 = std::max<index_t>(0, index_t(c.z() - ez)), i1 = std::min<index_t>(n, index_t(c.z() + ez) + 1);
        const index_t j0 = std::max<index_t>(0, index_t(c.y() - ey)), j1 = std::min<index_t>(n, index_t(c.y() + ey) + 1);
        for (index_t i = i0; i < i1; ++i)
          for (index_t j = j0; j < j1; ++j) {
            const auto [k0, k1] = cylinder_row(c, ax, h, r, double(j), double(i), n);
            if (k0 <= k1) cand.push_back({i, j, k0, k1});
          }
      }
      // Does it touch (26-neighbourhood) a particle already placed?
      bool touches = false;
      for (std::size_t v = 0; v < cand.size() && !touches; ++v) {
        const Span& sp = cand[v];
        const index_t a0 = std::max<index_t>(0, sp.k0 - 1), a1 = std::min<index_t>(n - 1, sp.k1 + 1);
        for (index_t dz = -1; dz <= 1 && !touches; ++dz)
          for (index_t dy = -1; dy <= 1 && !touches; ++dy)
            if (m.in_bounds(sp.i + dz, sp.j + dy, 0))
              touches = std::memchr(m.row(sp.i + dz, sp.j + dy) + a0, 1, std::size_t(a1 - a0 + 1)) != nullptr;
      }
      if (!touches || tries >= max_tries) break;
    }
    for (const Span& sp : cand)
      for (index_t k = sp.k0; k <= sp.k1; ++k) {
        std::uint8_t& v = m(sp.i, sp.j, k);
        filled += v == 0;
        v = 1;
      }
  }
  return m;
}

ct::Mask read_mask_npy(const std::string& file) {
  std::ifstream f(file, std::ios::binary);
  char magic[10];
  f.read(magic, 10);
  if (!f || std::memcmp(magic, "\x93NUMPY\x01\x00", 8) != 0) throw ct::InputError(file + ": not a .npy 1.0 file");
  const std::uint16_t hl = std::uint16_t(std::uint8_t(magic[8]) | (std::uint8_t(magic[9]) << 8));
  std::string header(hl, ' ');
  f.read(header.data(), hl);
  if (header.find("'|u1'") == std::string::npos) throw ct::InputError(file + ": not uint8: " + header);
  long long nz, ny, nx;
  if (std::sscanf(header.c_str() + header.find("'shape'"), "'shape': (%lld, %lld, %lld)", &nz, &ny, &nx) != 3)
    throw ct::InputError(file + ": no 3D shape in " + header);
  ct::Mask m = ct::Mask::uninitialized(ct::Shape{nz, ny, nx});
  f.read(reinterpret_cast<char*>(m.data()), std::streamsize(m.bytes()));
  if (!f) throw ct::InputError(file + ": truncated");
  return m;
}

double current_rss_bytes() {
  std::ifstream f("/proc/self/statm");
  long long pages_total = 0, pages_resident = 0;
  f >> pages_total >> pages_resident;
  return double(pages_resident) * double(sysconf(_SC_PAGESIZE));
}

std::string run_capture(const std::string& cmd) {
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return {};
  std::string out;
  char buf[4096];
  std::size_t k;
  while ((k = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, k);
  const int status = pclose(p);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw ct::ResourceError("command failed: " + cmd + "\n" + out);
  return out;
}
// The number after "key": in a one-line JSON object (enough for our own outputs).
double json_number(const std::string& s, const std::string& key) {
  const auto p = s.find("\"" + key + "\":");
  if (p == std::string::npos) throw ct::InputError("no " + key + " in: " + s);
  return std::strtod(s.c_str() + p + key.size() + 3, nullptr);
}

// ---- the functions measured ------------------------------------------------------------------------------------

enum class Fn { runs, volume };
const char* fn_name(Fn f) { return f == Fn::runs ? "label_runs" : "label"; }

void BM_paint_reused(benchmark::State& st, const ct::Mask* m) {
  const ct::RunLabels rl = ct::label_runs(*m, ct::Connectivity::c26);
  ct::Volume<std::uint32_t> v(m->shape());  // touched once, reused
  for (auto _ : st) {
    ct::paint_labels(rl, v.view());
    benchmark::DoNotOptimize(v.data());
  }
  st.SetItemsProcessed(st.iterations() * m->size());
}
void BM_fresh_volume(benchmark::State& st, const ct::Mask* m) {
  for (auto _ : st) {
    ct::Volume<std::uint32_t> v = ct::Volume<std::uint32_t>::uninitialized(m->shape());
    const auto lo = (reinterpret_cast<std::uintptr_t>(v.data()) + (2u << 20) - 1) & ~std::uintptr_t((2u << 20) - 1);
    const auto hi = (reinterpret_cast<std::uintptr_t>(v.data()) + v.bytes()) & ~std::uintptr_t((2u << 20) - 1);
    if (hi > lo) madvise(reinterpret_cast<void*>(lo), hi - lo, MADV_HUGEPAGE);  // as label_volume does
#pragma omp parallel for schedule(static)
    for (index_t i = 0; i < v.nz(); ++i) std::memset(v.row(i, 0), 0, std::size_t(v.ny() * v.nx()) * 4);
    benchmark::DoNotOptimize(v.data());
  }
  st.SetItemsProcessed(st.iterations() * m->size());
}

// Returns the component count.
index_t call(Fn f, const ct::Mask& m, ct::Connectivity c) {
  if (f == Fn::runs) {
    const ct::RunLabels rl = ct::label_runs(m, c);
    benchmark::DoNotOptimize(rl.runs.data());
    return rl.n_components;
  }
  const ct::Labels l = ct::label(m, c);
  benchmark::DoNotOptimize(l.labels.data());
  return l.n_components;
}

int child_main(const std::string& fn, int conn, const std::string& file) {
  const ct::Mask m = read_mask_npy(file);
  const double before = current_rss_bytes();
  const index_t n = call(fn == "label_runs" ? Fn::runs : Fn::volume, m, ct::connectivity_from_int(conn));
  std::printf("{\"n\": %lld, \"rss_before\": %.0f, \"peak_rss\": %.0f}\n", (long long)n, before,
              ct::bench::peak_rss_bytes());
  return 0;
}

// Collects the median of each benchmark while printing the usual console table.
struct MedianReporter : benchmark::ConsoleReporter {
  std::map<std::string, double> median_s;
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs)
      if (r.run_type == Run::RT_Aggregate && r.aggregate_name == "median")
        median_s[r.run_name.function_name + "/" + r.run_name.args] =
            r.GetAdjustedRealTime() / 1e3;  // ms → s (the benchmarks report in ms)
  }
};

}  // namespace

int main(int argc, char** argv) {
  // Run as ct runs: passive OpenMP waiting (libgomp reads it at load time, hence the re-execution); a value already
  // set in the environment is kept.
  if (!std::getenv("OMP_WAIT_POLICY")) {
    setenv("OMP_WAIT_POLICY", "PASSIVE", 1);
    execv("/proc/self/exe", argv);  // returns only on failure: then carry on with the default policy
  }
  if (argc == 5 && std::strcmp(argv[1], "--child") == 0) return child_main(argv[2], std::atoi(argv[3]), argv[4]);
  if (argc == 4 && std::strcmp(argv[1], "--write-npy") == 0) {
    const ct::Mask m = hexapod_core_mask(std::atoll(argv[2]));
    ct::bench::write_npy(argv[3], m, "|u1");
    return 0;
  }
  std::vector<index_t> sizes{256, 512};
  MaskParams mp;
  int reps = 5;
  bool rss = true;
  std::string python = "/usr/bin/python3";
  std::string peer = (fs::path(__FILE__).parent_path() / "peer_label.py").string();
  std::string dir = (fs::temp_directory_path() / ("ct-bench-label-" + std::to_string(getpid()))).string();
  std::vector<char*> gb_args{argv[0]};
  for (int a = 1; a < argc; ++a) {
    const std::string s = argv[a];
    auto next = [&]() -> std::string {
      if (a + 1 >= argc) throw ct::ParameterError(s + " needs a value");
      return argv[++a];
    };
    if (s == "--sizes") {
      sizes.clear();
      std::stringstream ss(next());
      for (std::string t; std::getline(ss, t, ',');) sizes.push_back(std::stoll(t));
    } else if (s == "--reps") reps = std::stoi(next());
    else if (s == "--d") mp.d_vox = std::stod(next());
    else if (s == "--L") mp.L_vox = std::stod(next());
    else if (s == "--fill") mp.fill = std::stod(next());
    else if (s == "--tries") mp.max_tries = std::stoi(next());
    else if (s == "--python") python = next();
    else if (s == "--peer") peer = next();
    else if (s == "--dir") dir = next();
    else if (s == "--no-rss") rss = false;
    else gb_args.push_back(argv[a]);
  }
  fs::create_directories(dir);
  struct RemoveDir {  // the .npy masks go, also when a step throws
    std::string d;
    ~RemoveDir() {
      std::error_code ec;
      fs::remove_all(d, ec);
    }
  } remove_dir{dir};
  const std::array<int, 2> conns{26, 6};
  const std::array<Fn, 2> fns{Fn::volume, Fn::runs};

  std::map<index_t, ct::Mask> masks;
  std::map<index_t, std::string> files;
  for (index_t n : sizes) {
    masks.emplace(n, hexapod_core_mask(n, mp));
    const ct::Mask& m = masks.at(n);
    files[n] = dir + "/hexapod_mask_" + std::to_string(n) + ".npy";
    ct::bench::write_npy(files[n], m, "|u1");
    index_t fg = 0;
    for (auto v : m) fg += v;
    const ct::RunLabels rl = ct::label_runs(m, ct::Connectivity::c26);
    index_t biggest = 0;
    for (const auto& s : rl.stats) biggest = std::max(biggest, s.voxels);
    fmt::print("mask {}³: {:.1f} % foreground, {} runs ({:.1f} voxels per run), {} components (26), largest {} "
               "voxels; runs + stats hold {:.3f} bytes per voxel\n",
               n, 100.0 * double(fg) / double(m.size()), rl.n_runs(), double(fg) / double(rl.n_runs()),
               rl.n_components, biggest, double(rl.bytes()) / double(m.size()));
    for (auto [name, fn] : {std::pair{"BM_paint_reused", &BM_paint_reused}, std::pair{"BM_fresh_volume", &BM_fresh_volume}})
      benchmark::RegisterBenchmark(name, fn, &m)
          ->Arg(n)
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime()
          ->Iterations(1)
          ->Repetitions(reps)
          ->ReportAggregatesOnly(true);
  }
  fmt::print("threads: {} (OpenMP), OMP_WAIT_POLICY={}\n", omp_get_max_threads(), std::getenv("OMP_WAIT_POLICY"));
  std::fflush(stdout);
  int gb_argc = int(gb_args.size());
  benchmark::Initialize(&gb_argc, gb_args.data());
  MedianReporter rep;
  benchmark::RunSpecifiedBenchmarks(&rep);

  // Ours and scipy's, interleaved call by call (the machine is shared: a paired run sees the same load), alternating
  // which goes first. scipy runs in a fresh process per call; only the call itself is timed, inside python.
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    const std::size_t h = v.size() / 2;
    return v.size() % 2 ? v[h] : 0.5 * (v[h - 1] + v[h]);
  };
  fmt::print("\n| size | conn | scipy.ndimage.label | ct::label (uint32 volume) | ratio | ct::label_runs | ratio | "
             "components (ours = scipy) |\n|---|---|---|---|---|---|---|---|\n");
  bool all_equal = true;
  std::vector<std::string> cpu_rows;
  for (index_t n : sizes)
    for (int c : conns) {
      const ct::Mask& m = masks.at(n);
      const ct::Connectivity cc = ct::connectivity_from_int(c);
      std::vector<double> ts, tv, tr, ratio_v, ratio_r, cs, cv, cr;  // wall and CPU (all threads) seconds
      index_t n_ours = -1, n_scipy = -2;
      for (int r = 0; r < reps; ++r) {
        double s_time = 0, v_time = 0, r_time = 0;
        auto ours = [&] {
          const double c0 = ct::bench::cpu_seconds();
          auto t0 = std::chrono::steady_clock::now();
          n_ours = call(Fn::volume, m, cc);
          auto t1 = std::chrono::steady_clock::now();
          const double c1 = ct::bench::cpu_seconds();
          call(Fn::runs, m, cc);
          auto t2 = std::chrono::steady_clock::now();
          const double c2 = ct::bench::cpu_seconds();
          v_time = std::chrono::duration<double>(t1 - t0).count();
          r_time = std::chrono::duration<double>(t2 - t1).count();
          cv.push_back(c1 - c0);
          cr.push_back(c2 - c1);
        };
        auto theirs = [&] {
          const std::string out = run_capture(fmt::format("'{}' '{}' time '{}' {} 1", python, peer, files[n], c));
          s_time = json_number(out, "median_s");
          cs.push_back(json_number(out, "median_cpu_s"));
          n_scipy = index_t(json_number(out, "n"));
        };
        if (r % 2) {
          ours();
          theirs();
        } else {
          theirs();
          ours();
        }
        ts.push_back(s_time);
        tv.push_back(v_time);
        tr.push_back(r_time);
        ratio_v.push_back(s_time / v_time);
        ratio_r.push_back(s_time / r_time);
      }
      all_equal = all_equal && n_ours == n_scipy;
      const double vox = double(n) * double(n) * double(n), s_m = median(ts), v_m = median(tv), r_m = median(tr);
      fmt::print("| {}³ | {} | {:.3f} s ({:.0f} Mvox/s) | {:.3f} s ({:.0f} Mvox/s) | {:.1f}× | {:.3f} s ({:.0f} Mvox/s) "
                 "| {:.1f}× | {} {} {} |\n",
                 n, c, s_m, vox / s_m / 1e6, v_m, vox / v_m / 1e6, median(ratio_v), r_m, vox / r_m / 1e6,
                 median(ratio_r), n_ours, n_ours == n_scipy ? "=" : "≠", n_scipy);
      cpu_rows.push_back(fmt::format("| {}³ | {} | {:.3f} s | {:.3f} s | {:.1f}× | {:.3f} s | {:.1f}× |", n, c, median(cs),
                                     median(cv), median(cs) / median(cv), median(cr), median(cs) / median(cr)));
      std::fflush(stdout);
    }
  fmt::print("(medians of {} interleaved calls each; ratio = median over the pairs of scipy time / ours)\n", reps);
  fmt::print("\nCPU time of the same calls (user + system, all threads; scipy runs on one thread, ours on {}):\n"
             "| size | conn | scipy.ndimage.label | ct::label | ratio | ct::label_runs | ratio |\n"
             "|---|---|---|---|---|---|---|\n",
             omp_get_max_threads());
  for (const auto& row : cpu_rows) fmt::print("{}\n", row);
  for (index_t n : sizes) {
    const double vox = double(n) * double(n) * double(n);
    if (!rep.median_s.count("BM_paint_reused/" + std::to_string(n)) ||
        !rep.median_s.count("BM_fresh_volume/" + std::to_string(n)))
      continue;  // filtered out
    const double tp = rep.median_s.at("BM_paint_reused/" + std::to_string(n)),
                 tf = rep.median_s.at("BM_fresh_volume/" + std::to_string(n));
    fmt::print("{}³: painting the 26-connected runs into a reused uint32 volume {:.3f} s ({:.0f} Mvox/s); allocating + "
               "zeroing a fresh uint32 volume {:.3f} s ({:.0f} Mvox/s)\n",
               n, tp, vox / tp / 1e6, tf, vox / tf / 1e6);
  }

  if (rss) {
    fmt::print("\nPeak RSS, one call per process (mask loaded first; working = peak − RSS before the call):\n"
               "| size | conn | function | peak RSS | working bytes/voxel | peak bytes/voxel |\n|---|---|---|---|---|---|\n");
    for (index_t n : sizes)
      for (int c : conns) {
        const double vox = double(n) * double(n) * double(n);
        auto row = [&](const std::string& name, const std::string& out) {
          const double before = json_number(out, "rss_before"), peak = json_number(out, "peak_rss");
          fmt::print("| {}³ | {} | {} | {:.0f} MiB | {:.2f} | {:.2f} |\n", n, c, name, peak / 1048576.0,
                     (peak - before) / vox, peak / vox);
        };
        row("scipy.ndimage.label", run_capture(fmt::format("'{}' '{}' rss '{}' {}", python, peer, files[n], c)));
        for (Fn f : fns)
          row(std::string("ct::") + fn_name(f),
              run_capture(fmt::format("'{}' --child {} {} '{}'", argv[0], fn_name(f), c, files[n])));
      }
  }
  if (!all_equal) {
    fmt::print(stderr, "component counts differ from scipy's\n");
    return 1;
  }
  return 0;
}
