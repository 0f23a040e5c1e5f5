// Benchmark of ct::skeletonize (Lee 1994 thinning) against skimage.morphology.skeletonize_3d on the same crop in
// the same run: one eroded hexapod at a generic pose, at the paper's resolution (d = 37, L = 370 voxels) and at half
// of it, eroded by d/3 (arm radius d/2 − d/3), cropped to its bounding box + 1 voxel. Medians of wall and CPU time,
// their ratio, voxel equality with the peer, and the peak RSS of each side in a fresh process.
//
//   bench_skeleton                         both resolutions, 5 reps ours / 3 reps peer
//   bench_skeleton --scales 0.5 --reps 3   smaller run; also --python PATH, --peer PATH, --dir DIR, --erode F
//                                          (erosion as a fraction of d, default 1/3), --no-rss
//   bench_skeleton --child SCALE ERODE     (internal) one call in a fresh process, prints its RSS as JSON
#include <omp.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <Eigen/Dense>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "bench_common.hpp"
#include "ct/skeleton.hpp"

using ct::index_t;

namespace {

double current_rss_bytes() {
  std::ifstream f("/proc/self/statm");
  long long pages_total = 0, pages_resident = 0;
  f >> pages_total >> pages_resident;
  return double(pages_resident) * double(sysconf(_SC_PAGESIZE));
}
double now_s() { return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count(); }
double cpu_s() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
}
double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}
std::string run_capture(const std::string& cmd) {
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return {};
  std::string out;
  char buf[4096];
  std::size_t k;
  while ((k = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, k);
  const int status = pclose(p);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) throw ct::ResourceError("command failed: " + cmd + "\n" + out);
  return out;
}
double json_number(const std::string& s, const std::string& key) {
  const auto p = s.find("\"" + key + "\":");
  if (p == std::string::npos) throw ct::InputError("no " + key + " in: " + s);
  return std::strtod(s.c_str() + p + key.size() + 3, nullptr);
}
// A uint8 .npy of known shape (the peer's output).
ct::Mask read_u8_npy(const std::string& file, ct::Shape s) {
  std::ifstream f(file, std::ios::binary);
  char magic[10];
  f.read(magic, 10);
  const std::uint16_t hl = std::uint16_t(std::uint8_t(magic[8]) | std::uint8_t(magic[9]) << 8);
  std::string header(hl, '\0');
  f.read(header.data(), hl);
  if (header.find("'|u1'") == std::string::npos) throw ct::InputError(file + ": expected uint8, header " + header);
  ct::Mask m(s);
  f.read(reinterpret_cast<char*>(m.data()), std::streamsize(m.bytes()));
  if (!f) throw ct::InputError(file + ": short file for shape " + ct::to_string(s));
  return m;
}

// The eroded hexapod: points within r_e = d/2 − erode·d of the three orthogonal axis segments of half-length
// L/2 − d/2, rotated by 20° about (1, 2, 3)/√14, cropped to its bounding box + 1 voxel of background.
ct::Mask eroded_hexapod(double scale, double erode) {
  const double d = 37.0 * scale, L = 370.0 * scale, r = d / 2 - erode * d, h = L / 2 - d / 2;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(20.0 * M_PI / 180.0, Eigen::Vector3d(1, 2, 3).normalized()).matrix();
  const index_t n = 2 * index_t(std::ceil(h + r)) + 3;
  const double c = 0.5 * double(n - 1);
  ct::Mask m(ct::Shape{n, n, n});
#pragma omp parallel for schedule(static)
  for (index_t i = 0; i < n; ++i)
    for (index_t j = 0; j < n; ++j)
      for (index_t k = 0; k < n; ++k) {
        const Eigen::Vector3d b = R.transpose() * Eigen::Vector3d(double(k) - c, double(j) - c, double(i) - c);
        bool in = false;
        for (int a = 0; a < 3 && !in; ++a) {
          Eigen::Vector3d q = Eigen::Vector3d::Zero();
          q[a] = std::clamp(b[a], -h, h);
          in = (b - q).squaredNorm() <= r * r;
        }
        m(i, j, k) = in;
      }
  index_t lo[3] = {n, n, n}, hi[3] = {0, 0, 0};
  for (index_t i = 0; i < n; ++i)
    for (index_t j = 0; j < n; ++j)
      for (index_t k = 0; k < n; ++k)
        if (m(i, j, k)) {
          const index_t p[3] = {i, j, k};
          for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], p[a]), hi[a] = std::max(hi[a], p[a] + 1);
        }
  for (int a = 0; a < 3; ++a) lo[a] = std::max<index_t>(0, lo[a] - 1), hi[a] = std::min<index_t>(n, hi[a] + 1);
  return ct::Mask::copy_of(m.crop({lo[0], lo[1], lo[2]}, {hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]}));
}

index_t count(const ct::Mask& m) {
  index_t s = 0;
  for (auto v : m) s += v != 0;
  return s;
}

// End points (one 26-neighbour) and branch voxels (more than two) of a skeleton.
std::pair<index_t, index_t> ends_and_branches(const ct::Mask& m) {
  index_t ends = 0, branches = 0;
  for (index_t i = 0; i < m.nz(); ++i)
    for (index_t j = 0; j < m.ny(); ++j)
      for (index_t k = 0; k < m.nx(); ++k) {
        if (!m(i, j, k)) continue;
        int nb = 0;
        for (index_t dz = -1; dz <= 1; ++dz)
          for (index_t dy = -1; dy <= 1; ++dy)
            for (index_t dx = -1; dx <= 1; ++dx)
              nb += (dz || dy || dx) && m.in_bounds(i + dz, j + dy, k + dx) && m(i + dz, j + dy, k + dx);
        ends += nb == 1;
        branches += nb > 2;
      }
  return {ends, branches};
}

int child_main(double scale, double erode, bool thin) {
  const ct::Mask m = eroded_hexapod(scale, erode);
  const double before = current_rss_bytes();
  const ct::Mask s = ct::skeletonize(m, {.preserve_thin = thin});
  std::printf("{\"n\": %lld, \"rss_before\": %.0f, \"peak_rss\": %.0f}\n", (long long)count(s), before,
              ct::bench::peak_rss_bytes());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 5 && std::strcmp(argv[1], "--child") == 0)
    return child_main(std::atof(argv[2]), std::atof(argv[3]), std::atoi(argv[4]) != 0);
  std::vector<double> scales = {1.0, 0.5};
  int reps = 5, peer_reps = 3;
  double erode = 1.0 / 3.0;
  bool rss = true;
  std::string python = "/usr/bin/python3",
              peer = std::string(__FILE__).substr(0, std::string(__FILE__).rfind('/') + 1) + "peer_skeleton.py",
              dir = "/tmp";
  for (int a = 1; a < argc; ++a) {
    const std::string s = argv[a];
    auto next = [&]() -> std::string {
      if (a + 1 >= argc) throw ct::ParameterError(s + " needs a value");
      return argv[++a];
    };
    if (s == "--scales") {
      scales.clear();
      const std::string v = next();
      for (std::size_t p = 0; p < v.size();) {
        scales.push_back(std::atof(v.c_str() + p));
        const auto q = v.find(',', p);
        p = q == std::string::npos ? v.size() : q + 1;
      }
    } else if (s == "--reps") {
      reps = std::atoi(next().c_str());
      peer_reps = std::max(1, std::min(reps, 3));
    } else if (s == "--python")
      python = next();
    else if (s == "--peer")
      peer = next();
    else if (s == "--dir")
      dir = next();
    else if (s == "--erode")
      erode = std::atof(next().c_str());
    else if (s == "--no-rss")
      rss = false;
    else
      throw ct::ParameterError("unknown option " + s);
  }
  std::printf("bench_skeleton: %d OpenMP threads available, erosion %.3f d, %d reps (peer %d)\n", omp_get_max_threads(),
              erode, reps, peer_reps);
  char self_buf[4096] = {};
  const ssize_t self_len = readlink("/proc/self/exe", self_buf, sizeof self_buf - 1);
  const std::string self = self_len > 0 ? std::string(self_buf, std::size_t(self_len)) : std::string(argv[0]);
  index_t total_differ = 0;
  for (double scale : scales) {
    const ct::Mask m = eroded_hexapod(scale, erode);
    const std::string in = dir + "/bench_skeleton_in.npy", out = dir + "/bench_skeleton_peer.npy";
    ct::bench::write_npy(in, m, "|u1");
    std::printf("\nscale %.2f: d = %.1f, L = %.0f voxels, arm radius %.2f; crop %s = %.1f M voxels, %lld foreground\n",
                scale, 37.0 * scale, 370.0 * scale, 37.0 * scale * (0.5 - erode), ct::to_string(m.shape()).c_str(),
                double(m.size()) / 1e6, (long long)count(m));
    std::vector<double> wall, cpu, wall_thin;
    ct::Mask sk, sk_thin;
    for (int r = 0; r < reps; ++r) {
      const double t0 = now_s(), c0 = cpu_s();
      sk = ct::skeletonize(m);
      wall.push_back(now_s() - t0);
      cpu.push_back(cpu_s() - c0);
      const double t1 = now_s();
      sk_thin = ct::skeletonize(m, {.preserve_thin = true});
      wall_thin.push_back(now_s() - t1);
    }
    const std::string pj = run_capture("'" + python + "' '" + peer + "' time '" + in + "' " +
                                       std::to_string(peer_reps) + " '" + out + "'");
    const ct::Mask ref = read_u8_npy(out, m.shape());
    index_t differ = 0;
    for (index_t v = 0; v < m.size(); ++v) differ += (sk[v] != 0) != (ref[v] != 0);
    total_differ += differ;
    const double ours = median(wall), theirs = json_number(pj, "median_s");
    const auto [e0, b0] = ends_and_branches(sk);
    const auto [e1, b1] = ends_and_branches(sk_thin);
    std::printf(
        "  ct::skeletonize            median %.3f s (CPU %.3f s), %lld skeleton voxels (%lld end points, "
        "%lld branch voxels)\n",
        ours, median(cpu), (long long)count(sk), (long long)e0, (long long)b0);
    std::printf(
        "  ct::skeletonize preserve   median %.3f s, %lld skeleton voxels (%lld end points, %lld branch voxels)\n",
        median(wall_thin), (long long)count(sk_thin), (long long)e1, (long long)b1);
    std::printf("  skimage skeletonize_3d     median %.3f s (CPU %.3f s), %lld skeleton voxels\n", theirs,
                json_number(pj, "median_cpu_s"), (long long)json_number(pj, "n"));
    std::printf("  ratio skimage / ct         %.1fx   voxels differing from skimage: %lld\n", theirs / ours,
                (long long)differ);
    if (rss) {
      char cmd[64];
      std::snprintf(cmd, sizeof cmd, " --child %.6f %.6f 0", scale, erode);
      const std::string cj = run_capture("'" + self + "'" + std::string(cmd));
      const std::string qj = run_capture("'" + python + "' '" + peer + "' rss '" + in + "'");
      std::printf("  peak RSS: ct %.1f MB (%.1f MB before the call), skimage %.1f MB (%.1f MB before); mask %.1f MB\n",
                  json_number(cj, "peak_rss") / 1e6, json_number(cj, "rss_before") / 1e6,
                  json_number(qj, "peak_rss") / 1e6, json_number(qj, "rss_before") / 1e6, double(m.bytes()) / 1e6);
    }
    std::remove(in.c_str());
    std::remove(out.c_str());
  }
  // skeletonize_each: 8 half-resolution crops, 1 vs 2 threads.
  {
    const ct::Mask m = eroded_hexapod(0.5, erode);
    std::vector<ct::MaskView> views(8, m.view());
    double t[2];
    for (int nt = 1; nt <= 2; ++nt) {
      omp_set_num_threads(nt);
      std::vector<double> w;
      for (int r = 0; r < std::max(1, reps / 2); ++r) {
        const double t0 = now_s();
        const auto s = ct::skeletonize_each(views);
        w.push_back(now_s() - t0);
      }
      t[nt - 1] = median(w);
    }
    std::printf("\nskeletonize_each, 8 half-resolution crops: 1 thread %.3f s, 2 threads %.3f s (speed-up %.2fx)\n",
                t[0], t[1], t[0] / t[1]);
  }
  // RESULTS.md states the skeleton is voxel-identical to skimage's: the bench fails when it is not
  if (total_differ != 0) {
    std::fprintf(stderr, "FAILED: %lld voxels differ from skimage's skeletonize_3d\n", (long long)total_differ);
    return 1;
  }
  return 0;
}
