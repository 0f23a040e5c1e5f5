// Exact EDT and erosion: voxels per second and peak bytes per voxel, on a synthetic hexapod mask (make_mask below)
// at 256³ and 512³ (erosion also at 64³, a mask that stays in the L2 cache: the kernel's arithmetic without the memory
// traffic). bench/peer_distance.py drives it and runs scipy.ndimage.distance_transform_edt on the same
// mask in the same run.
//   bench_distance [--benchmark_...]         Google Benchmark timings (the mask is generated, or read from
//                                            $CT_BENCH_MASK_DIR/hexapod_mask_<N>.npy when that file exists)
//   bench_distance --write-npy N FILE        write the N³ mask (uint8 .npy) for the peer script
//   bench_distance --once FUNC FILE          load the mask, run FUNC once, print one JSON line with the wall and CPU
//                                            time (user + system, all threads) and the peak RSS before/after (ru_maxrss of this process); FUNC is one of
//                                            edt_sq, edt, erode, erode_stream
// Erosion radius: d/3 of the arm diameter d = 12 voxels, i.e. 4 voxels (the paper's rule).
#include <benchmark/benchmark.h>
#include <omp.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <stdexcept>
#include <string>

#include <Eigen/Dense>

#include "bench_common.hpp"
#include "ct/distance.hpp"

namespace {

constexpr double kArmDiameterVox = 12.0;  // arm diameter d
constexpr double kSpanVox = 40.0;         // tip-to-tip span L (α = L/d = 3.3, one of the paper's shapes)
const ct::Radius kRadius = ct::Radius::vox(kArmDiameterVox / 3.0);
constexpr ct::index_t kStreamSlab = 16;  // slab size of the streaming erosion (a reader's slab)

// n³ voxels of hexapods at random positions and orientations (no overlap check): each the union of three
// orthogonal capsules of diameter d and tip-to-tip span L through its centre (ct::StarShape's model), a voxel being
// foreground when its centre is inside. The particle count aims at 15 % solid (before overlaps); deterministic.
ct::Mask make_mask(ct::index_t n, double d_vox = kArmDiameterVox, double L_vox = kSpanVox, std::uint64_t seed = 42) {
  ct::Mask m(ct::Shape{n, n, n});
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double r = 0.5 * d_vox, h = 0.5 * (L_vox - d_vox);
  const double vp = 3.0 * M_PI * r * r * 2.0 * h + 4.0 / 3.0 * M_PI * r * r * r;
  const int count = std::max(1, int(0.15 * double(n) * double(n) * double(n) / vp));
  for (int p = 0; p < count; ++p) {
    const double c[3] = {u(rng) * double(n), u(rng) * double(n), u(rng) * double(n)};  // x, y, z
    Eigen::Quaterniond q(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
    q.normalize();
    const Eigen::Matrix3d R = q.toRotationMatrix();  // columns: body axes in the lab frame
    const double ext = h + r + 1;
    auto lo = [&](double x) { return std::max<ct::index_t>(0, ct::index_t(std::floor(x - ext))); };
    auto hi = [&](double x) { return std::min<ct::index_t>(n, ct::index_t(std::ceil(x + ext)) + 1); };
#pragma omp parallel for schedule(static)
    for (ct::index_t i = lo(c[2]); i < hi(c[2]); ++i)
      for (ct::index_t j = lo(c[1]); j < hi(c[1]); ++j)
        for (ct::index_t k = lo(c[0]); k < hi(c[0]); ++k) {
          const Eigen::Vector3d b =
              R.transpose() * Eigen::Vector3d(double(k) - c[0], double(j) - c[1], double(i) - c[2]);
          bool inside = false;
          for (int a = 0; a < 3 && !inside; ++a) {  // distance to the segment [−h, h] along body axis a
            const double t = std::clamp(b[a], -h, h);
            inside = b.squaredNorm() - b[a] * b[a] + (b[a] - t) * (b[a] - t) <= r * r;
          }
          if (inside) m(i, j, k) = 1;
        }
  }
  return m;
}

// Reads a uint8 .npy (C order) straight into a Mask: no second copy, so the RSS before the call is input + binary.
ct::Mask read_mask_npy(const std::string& file) {
  std::ifstream f(file, std::ios::binary);
  char magic[10];
  f.read(magic, 10);
  if (!f || std::memcmp(magic, "\x93NUMPY", 6) != 0) throw std::runtime_error(file + ": not a .npy file");
  std::uint32_t hl = 0;
  if (magic[6] == 1) {
    hl = std::uint8_t(magic[8]) | (std::uint32_t(std::uint8_t(magic[9])) << 8);
  } else {
    char more[2];
    f.read(more, 2);
    hl = std::uint8_t(magic[8]) | (std::uint32_t(std::uint8_t(magic[9])) << 8) |
         (std::uint32_t(std::uint8_t(more[0])) << 16) | (std::uint32_t(std::uint8_t(more[1])) << 24);
  }
  std::string h(hl, ' ');
  f.read(h.data(), hl);
  if (h.find("|u1") == std::string::npos && h.find("|b1") == std::string::npos)
    throw std::runtime_error(file + ": expected a uint8 array, header " + h);
  long long nz = 0, ny = 0, nx = 0;
  const auto p = h.find('(', h.find("shape"));
  if (std::sscanf(h.c_str() + p, "(%lld, %lld, %lld)", &nz, &ny, &nx) != 3)
    throw std::runtime_error(file + ": expected a 3D array, header " + h);
  ct::Mask m = ct::Mask::uninitialized(ct::Shape{nz, ny, nx});
  f.read(reinterpret_cast<char*>(m.data()), std::streamsize(m.bytes()));
  if (!f) throw std::runtime_error(file + ": truncated");
  return m;
}

const ct::Mask& mask(ct::index_t n) {
  static std::map<ct::index_t, ct::Mask> cache;
  auto it = cache.find(n);
  if (it == cache.end()) {
    const char* dir = std::getenv("CT_BENCH_MASK_DIR");
    const std::string file = dir ? std::string(dir) + "/hexapod_mask_" + std::to_string(n) + ".npy" : "";
    it = cache.emplace(n, dir && std::filesystem::exists(file) ? read_mask_npy(file) : make_mask(n)).first;
  }
  return it->second;
}

ct::index_t stream_erode(const ct::Mask& m) {  // the pipeline's shape: slabs in, slabs out (counted, dropped)
  ct::Eroder er(m.shape(), kRadius, m.spacing());
  ct::index_t kept = 0;
  auto count = [&](const ct::Mask& part) {
    for (auto v : part) kept += v;
  };
  for (ct::index_t z = 0; z < m.nz(); z += kStreamSlab)
    count(er.push(m.view().slab(z, std::min(kStreamSlab, m.nz() - z))));
  count(er.finish());
  return kept;
}

void BM_DistanceTransformSq(benchmark::State& st) {
  const ct::Mask& m = mask(st.range(0));
  for (auto _ : st) benchmark::DoNotOptimize(ct::distance_transform_sq(m, ct::Spacing{}).data());
  st.SetItemsProcessed(st.iterations() * m.size());
}
void BM_DistanceTransform(benchmark::State& st) {
  const ct::Mask& m = mask(st.range(0));
  for (auto _ : st) benchmark::DoNotOptimize(ct::distance_transform(m, ct::Spacing{}).data());
  st.SetItemsProcessed(st.iterations() * m.size());
}
void BM_Erode(benchmark::State& st) {
  const ct::Mask& m = mask(st.range(0));
  for (auto _ : st) benchmark::DoNotOptimize(ct::erode(m, kRadius).data());
  st.SetItemsProcessed(st.iterations() * m.size());
}
void BM_ErodeStreaming(benchmark::State& st) {
  const ct::Mask& m = mask(st.range(0));
  for (auto _ : st) benchmark::DoNotOptimize(stream_erode(m));
  st.SetItemsProcessed(st.iterations() * m.size());
}

BENCHMARK(BM_DistanceTransformSq)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_DistanceTransform)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Erode)->Arg(64)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_ErodeStreaming)->Arg(64)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();

int run_once(const std::string& func, const std::string& file) {
  const ct::Mask m = read_mask_npy(file);
  const double before = ct::bench::peak_rss_bytes();
  const double c0 = ct::bench::cpu_seconds();
  const auto t0 = std::chrono::steady_clock::now();
  double out_bytes = 0, sum = 0, secs = 0, cpu = 0;
  long long kept = -1;
  auto stop = [&] {
    secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    cpu = ct::bench::cpu_seconds() - c0;
  };
  auto total = [&](const ct::Volume<float>& d) {  // a checksum for the peer: Σ over the voxels, in double
    double acc = 0;
#pragma omp parallel for reduction(+ : acc) schedule(static)
    for (ct::index_t i = 0; i < d.size(); ++i) acc += double(d[i]);
    return acc;
  };
  if (func == "edt_sq") {
    const auto d = ct::distance_transform_sq(m, ct::Spacing{});
    stop();
    out_bytes = double(d.bytes());
    sum = total(d);
  } else if (func == "edt") {
    const auto d = ct::distance_transform(m, ct::Spacing{});
    stop();
    out_bytes = double(d.bytes());
    sum = total(d);
  } else if (func == "erode") {
    const auto e = ct::erode(m, kRadius);
    stop();
    out_bytes = double(e.bytes());
    kept = 0;
    for (auto v : e) kept += v;
  } else if (func == "erode_stream") {
    kept = stream_erode(m);  // outputs are dropped slab by slab: the peak is the window
    stop();
  } else {
    std::fprintf(stderr, "unknown function %s\n", func.c_str());
    return 2;
  }
  const double after = ct::bench::peak_rss_bytes();
  std::printf(
      "{\"func\": \"%s\", \"n\": %lld, \"threads\": %d, \"seconds\": %.4f, \"cpu_seconds\": %.4f, "
      "\"maxrss_before\": %.0f, \"maxrss_after\": %.0f, \"output_bytes\": %.0f, \"kept\": %lld, \"sum\": %.17g}\n",
      func.c_str(), (long long)m.nz(), omp_get_max_threads(), secs, cpu, before, after, out_bytes, kept, sum);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc == 4 && std::strcmp(argv[1], "--write-npy") == 0) {
    const ct::Mask m = make_mask(std::atoll(argv[2]));
    ct::bench::write_npy(argv[3], m, "|u1");
    long long fg = 0;
    for (auto v : m) fg += v;
    std::printf("{\"n\": %lld, \"foreground\": %.4f}\n", (long long)m.nz(), double(fg) / double(m.size()));
    return 0;
  }
  if (argc == 4 && std::strcmp(argv[1], "--once") == 0) return run_once(argv[2], argv[3]);
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
