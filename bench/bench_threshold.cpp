// Otsu: voxels per second against one plain read of the data (the bound the issue sets), at 256³ and 512³.
//   bench_threshold [--benchmark_...]             Google Benchmark timings
//   bench_threshold --write-npy N FILE             write the N³ benchmark volume for bench/peer_threshold.py
#include <benchmark/benchmark.h>

#include <cstring>
#include <map>

#include "bench_common.hpp"
#include "ct/threshold.hpp"

namespace {

const ct::Volume<std::uint16_t>& volume(ct::index_t n) {
  static std::map<ct::index_t, ct::Volume<std::uint16_t>> cache;
  auto it = cache.find(n);
  if (it == cache.end()) it = cache.emplace(n, ct::bench::hexapod_volume(n)).first;
  return it->second;
}

void BM_ReadOnce(benchmark::State& st) {  // the floor: sum every voxel once, 2 threads
  const auto& v = volume(st.range(0));
  for (auto _ : st) {
    std::uint64_t s = 0;
#pragma omp parallel for reduction(+ : s) schedule(static)
    for (ct::index_t m = 0; m < v.size(); ++m) s += v[m];
    benchmark::DoNotOptimize(s);
  }
  st.SetItemsProcessed(st.iterations() * v.size());
}

void BM_OtsuGlobal(benchmark::State& st) {
  const auto& v = volume(st.range(0));
  for (auto _ : st) benchmark::DoNotOptimize(ct::otsu_threshold(v.view()));
  st.SetItemsProcessed(st.iterations() * v.size());
}

void BM_OtsuPerSlice(benchmark::State& st) {
  const auto& v = volume(st.range(0));
  const auto g = ct::otsu_threshold(v.view());
  for (auto _ : st) benchmark::DoNotOptimize(ct::otsu_threshold_per_slice(v.view(), g));
  st.SetItemsProcessed(st.iterations() * v.size());
}

void BM_Binarize(benchmark::State& st) {
  const auto& v = volume(st.range(0));
  const auto g = ct::otsu_threshold(v.view());
  for (auto _ : st) benchmark::DoNotOptimize(ct::binarize(v.view(), g));
  st.SetItemsProcessed(st.iterations() * v.size());
}

BENCHMARK(BM_ReadOnce)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_OtsuGlobal)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_OtsuPerSlice)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(BM_Binarize)->Arg(256)->Arg(512)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  if (argc == 4 && std::strcmp(argv[1], "--write-npy") == 0) {
    const auto& v = volume(std::atoll(argv[2]));
    ct::bench::write_npy(argv[3], v, "<u2");
    std::printf("otsu %u\n", unsigned(ct::otsu_threshold(v.view())));
    return 0;
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
