// The machine's memory bandwidth, the limit the streamed stages are held against in bench/RESULTS.md (the
// paper-scale per-stage table). STREAM-like kernels (McCalpin, "Memory bandwidth and machine balance in current high
// performance computers", IEEE TCCA Newsletter 1995) over buffers far beyond the last-level cache:
//   read   s += a[i]            (8 bytes moved per element)
//   write  a[i] = c             (8; write-allocate traffic not counted, as STREAM does not)
//   copy   b[i] = a[i]          (16)
//   triad  b[i] = a[i] + q c[i] (24)
//   touch  the first write to freshly mapped memory (page faults included): what a fresh copy of a scan pays
// at 1 and at 2 threads (OpenMP, static schedule), each kernel repeated, the rounds interleaved (kernel by kernel,
// thread count by thread count) so a noisy neighbour hits all of them alike; printed: the median GB/s (10⁹ bytes)
// with min–max over the rounds.
//   bench_memory [--gib G] [--rounds N]        (default 2 GiB per buffer, 5 rounds)
// Nothing is asserted: it measures the machine, not libct.
#include <omp.h>
#include <sys/mman.h>

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

namespace {

using clock_type = std::chrono::steady_clock;

double seconds_since(clock_type::time_point t0) {
  return std::chrono::duration<double>(clock_type::now() - t0).count();
}

struct Buffers {
  std::vector<std::uint64_t> a, b, c;
};

volatile std::uint64_t g_sink = 0;  // keeps the read kernel's sum alive

// One kernel at `threads` threads: the bytes it moved over its wall time, GB/s.
double run_kernel(const std::string& kernel, Buffers& m, int threads, std::size_t touch_bytes) {
  const std::int64_t n = static_cast<std::int64_t>(m.a.size());
  std::uint64_t* a = m.a.data();
  std::uint64_t* b = m.b.data();
  const std::uint64_t* c = m.c.data();
  const auto t0 = clock_type::now();
  double bytes = 0;
  if (kernel == "read") {
    std::uint64_t s = 0;
#pragma omp parallel for num_threads(threads) schedule(static) reduction(+ : s)
    for (std::int64_t i = 0; i < n; ++i) s += a[i];
    g_sink = g_sink + s;
    bytes = 8.0 * double(n);
  } else if (kernel == "write") {
#pragma omp parallel for num_threads(threads) schedule(static)
    for (std::int64_t i = 0; i < n; ++i) b[i] = std::uint64_t(i);
    bytes = 8.0 * double(n);
  } else if (kernel == "copy") {
#pragma omp parallel for num_threads(threads) schedule(static)
    for (std::int64_t i = 0; i < n; ++i) b[i] = a[i];
    bytes = 16.0 * double(n);
  } else if (kernel == "triad") {
#pragma omp parallel for num_threads(threads) schedule(static)
    for (std::int64_t i = 0; i < n; ++i) b[i] = a[i] + 3 * c[i];
    bytes = 24.0 * double(n);
  } else {  // touch: fresh anonymous memory, written once
    void* p = mmap(nullptr, touch_bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED) {
      std::fprintf(stderr, "bench_memory: mmap of %zu bytes failed\n", touch_bytes);
      std::exit(1);
    }
    const auto t1 = clock_type::now();
    auto* q = static_cast<std::uint64_t*>(p);
    const std::int64_t k = static_cast<std::int64_t>(touch_bytes / 8);
#pragma omp parallel for num_threads(threads) schedule(static)
    for (std::int64_t i = 0; i < k; ++i) q[i] = std::uint64_t(i);
    const double s = seconds_since(t1);
    munmap(p, touch_bytes);
    return double(touch_bytes) / s / 1e9;
  }
  return bytes / seconds_since(t0) / 1e9;
}

}  // namespace

int main(int argc, char** argv) {
  double gib = 2.0;
  int rounds = 5;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if ((a == "--gib" || a == "--rounds") && i + 1 < argc) {
      const double v = std::atof(argv[++i]);
      if (a == "--gib") gib = v;
      else rounds = static_cast<int>(v);
    } else {
      std::fprintf(stderr, "usage: bench_memory [--gib G] [--rounds N]\n");
      return 2;
    }
  }
  if (!(gib >= 0.25 && gib <= 64) || rounds < 1 || rounds > 100) {
    std::fprintf(stderr, "bench_memory: --gib must lie in [0.25, 64], --rounds in [1, 100]\n");
    return 2;
  }
  const std::size_t bytes = static_cast<std::size_t>(gib * double(1ull << 30));
  Buffers m;
  m.a.assign(bytes / 8, 1);  // touched here, so the timed kernels see no page faults
  m.b.assign(bytes / 8, 2);
  m.c.assign(bytes / 8, 3);
  const std::vector<std::string> kernels{"read", "write", "copy", "triad", "touch"};
  const std::vector<int> threads{1, 2};
  std::map<std::pair<std::string, int>, std::vector<double>> gbs;
  for (int r = 0; r < rounds; ++r)
    for (const auto& k : kernels)
      for (const int t : threads) gbs[{k, t}].push_back(run_kernel(k, m, t, bytes));
  std::printf("memory bandwidth, GB/s (10^9 bytes/s): median [min-max] of %d rounds, %.2f GiB buffers, %d cores\n",
              rounds, gib, omp_get_num_procs());
  std::printf("%-6s %24s %24s\n", "kernel", "1 thread", "2 threads");
  for (const auto& k : kernels) {
    std::printf("%-6s", k.c_str());
    for (const int t : threads) {
      std::vector<double> v = gbs[{k, t}];
      std::sort(v.begin(), v.end());
      char cell[64];
      std::snprintf(cell, sizeof cell, "%.2f [%.2f-%.2f]", v[v.size() / 2], v.front(), v.back());
      std::printf(" %24s", cell);
    }
    std::printf("\n");
  }
  return 0;
}
