"""EDT and erosion side by side with scipy.ndimage.distance_transform_edt, on the same hexapod mask, in the same run.

Driver (run it with Debian's python, the one that has scipy):
    /usr/bin/python3 bench/peer_distance.py run --bench BUILD/bench/bench_distance [--sizes 256 512]
        [--workdir DIR] [--reps 3] [--scipy-runs 3 1] [--threads 2]
  1. `bench_distance --write-npy N DIR/hexapod_mask_N.npy` writes the mask (uint8, C order) once per size;
  2. Google Benchmark timings of libct (median of --reps repetitions; the bench reads the same .npy);
  3. one process per function (`bench_distance --once FUNC FILE`) for the peak RSS (ru_maxrss) before/after;
  4. one process per scipy run (`peer_distance.py scipy FILE R`): distance_transform_edt, then (edt >= R) for the
     erosion, with its ru_maxrss before/after; --scipy-runs gives the number of runs per size (36 s and 6.5 GB at
     512³: once is enough);
  5. when Debian's ITK is installed (apt-get install libinsighttoolkit5-dev; --no-itk skips it), ITK's
     SignedMaurerDistanceMapImageFilter on the same mask, same threads (built once from the source below into
     DIR/itk with cmake). Its inside distances are measured to the object's boundary, a different definition:
     only its time and memory are compared;
  6. checks that both sides agree (Σ of the distances, number of voxels kept by the erosion) and prints the table.
Bytes per voxel "beyond input and output" = (peak RSS after − peak RSS before − output bytes) / voxels, where
"before" is measured after the mask has been loaded.
"""
import json
import os
import resource
import statistics
import subprocess
import sys
import time


def maxrss_bytes():
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def scipy_once(path, radius_vox):
    import numpy as np
    from scipy import ndimage

    m = np.load(path)
    before = maxrss_bytes()
    t0 = time.perf_counter()
    d = ndimage.distance_transform_edt(m)
    t1 = time.perf_counter()
    e = d >= radius_vox
    e &= m.astype(bool)
    t2 = time.perf_counter()
    after = maxrss_bytes()
    print(json.dumps({"n": int(m.shape[0]), "edt_seconds": t1 - t0, "threshold_seconds": t2 - t1,
                      "maxrss_before": before, "maxrss_after": after, "output_bytes": int(d.nbytes),
                      "sum": float(d.sum(dtype=np.float64)), "kept": int(e.sum()),
                      "scipy": __import__("scipy").__version__}))


ITK_SOURCE = r"""
// ITK's SignedMaurerDistanceMapImageFilter on a uint8 .npy mask: time and ru_maxrss before/after, one JSON line.
#include <itkImage.h>
#include <itkImportImageFilter.h>
#include <itkMultiThreaderBase.h>
#include <itkSignedMaurerDistanceMapImageFilter.h>
#include <sys/resource.h>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>
static double rss() { rusage u{}; getrusage(RUSAGE_SELF, &u); return double(u.ru_maxrss) * 1024.0; }
int main(int argc, char** argv) {
  if (argc < 3) return 2;
  const int threads = std::atoi(argv[2]);
  std::ifstream f(argv[1], std::ios::binary);
  char m[10]; f.read(m, 10);
  const unsigned hl = unsigned((unsigned char)m[8]) | (unsigned((unsigned char)m[9]) << 8);
  std::string h(hl, ' '); f.read(h.data(), hl);
  long long nz, ny, nx;
  std::sscanf(h.c_str() + h.find('(', h.find("shape")), "(%lld, %lld, %lld)", &nz, &ny, &nx);
  const std::size_t n = std::size_t(nz * ny * nx);
  auto* buf = new unsigned char[n];
  f.read(reinterpret_cast<char*>(buf), std::streamsize(n));
  using In = itk::Image<unsigned char, 3>;
  using Out = itk::Image<float, 3>;
  auto imp = itk::ImportImageFilter<unsigned char, 3>::New();
  In::SizeType size; size[0] = nx; size[1] = ny; size[2] = nz;
  In::IndexType start; start.Fill(0);
  In::RegionType region(start, size);
  imp->SetRegion(region);
  imp->SetImportPointer(buf, n, false);
  imp->Update();
  itk::MultiThreaderBase::SetGlobalDefaultNumberOfThreads(threads);
  const double before = rss();
  auto t0 = std::chrono::steady_clock::now();
  auto dm = itk::SignedMaurerDistanceMapImageFilter<In, Out>::New();
  dm->SetInput(imp->GetOutput());
  dm->SetSquaredDistance(false);
  dm->SetUseImageSpacing(true);
  dm->SetInsideIsPositive(true);
  dm->SetBackgroundValue(0);
  dm->SetNumberOfWorkUnits(threads);
  dm->Update();
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const double after = rss();
  const float* d = dm->GetOutput()->GetBufferPointer();
  double sum = 0;
  for (std::size_t i = 0; i < n; ++i) if (d[i] > 0) sum += d[i];
  std::printf("{\"n\": %lld, \"threads\": %d, \"seconds\": %.4f, \"maxrss_before\": %.0f, \"maxrss_after\": %.0f, "
              "\"output_bytes\": %.0f, \"sum_inside\": %.17g}\n", nz, threads, secs, before, after, double(n) * 4, sum);
  delete[] buf;
  return 0;
}
"""

ITK_CMAKE = """cmake_minimum_required(VERSION 3.16)
project(itk_edt C CXX)
find_package(ITK REQUIRED COMPONENTS ITKCommon ITKDistanceMap)
include(${ITK_USE_FILE})
add_executable(itk_edt itk_edt.cpp)
target_link_libraries(itk_edt ${ITK_LIBRARIES})
"""


def build_itk(workdir):
    """Builds the ITK peer once; returns its path, or None when ITK is not installed or does not build."""
    src = os.path.join(workdir, "itk")
    exe = os.path.join(src, "build", "itk_edt")
    if os.path.exists(exe):
        return exe
    if not any(os.path.isdir(os.path.join(d, n)) for d in ("/usr/lib/cmake", "/usr/lib/x86_64-linux-gnu/cmake")
               if os.path.isdir(d) for n in os.listdir(d) if n.startswith("ITK-")):
        return None
    os.makedirs(src, exist_ok=True)
    with open(os.path.join(src, "itk_edt.cpp"), "w") as f:
        f.write(ITK_SOURCE)
    with open(os.path.join(src, "CMakeLists.txt"), "w") as f:
        f.write(ITK_CMAKE)
    for cmd in (["cmake", "-S", src, "-B", os.path.join(src, "build"), "-DCMAKE_BUILD_TYPE=Release"],
                ["cmake", "--build", os.path.join(src, "build"), "-j2"]):
        if subprocess.run(cmd, capture_output=True).returncode != 0:
            print("ITK peer does not build: skipped")
            return None
    return exe


def sh(cmd, env=None):
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if r.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}")
    return r.stdout


def last_json(text):
    return json.loads([l for l in text.splitlines() if l.startswith("{")][-1])


def run(args):
    import argparse

    p = argparse.ArgumentParser()
    p.add_argument("--bench", required=True)
    p.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    p.add_argument("--workdir", default="/tmp/ct-bench-distance")
    p.add_argument("--reps", type=int, default=3)
    p.add_argument("--scipy-runs", type=int, nargs="+", default=[3, 1], help="runs per size, in --sizes order")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--radius", type=float, default=4.0, help="must match bench_distance's kRadius (d/3, voxels)")
    p.add_argument("--no-itk", action="store_true")
    a = p.parse_args(args)
    os.makedirs(a.workdir, exist_ok=True)
    itk = None if a.no_itk else build_itk(a.workdir)
    env = dict(os.environ, OMP_NUM_THREADS=str(a.threads), CT_BENCH_MASK_DIR=a.workdir)
    rows = []
    for idx, n in enumerate(a.sizes):
        path = os.path.join(a.workdir, f"hexapod_mask_{n}.npy")
        if not os.path.exists(path):
            info = last_json(sh([a.bench, "--write-npy", str(n), path]))
            print(f"mask {n}³ written: foreground {info['foreground']:.4f}", flush=True)
        nvox = n ** 3
        # libct timings (Google Benchmark, median of the repetitions)
        gb = json.loads(sh([a.bench, f"--benchmark_filter=/{n}/", f"--benchmark_repetitions={a.reps}",
                            "--benchmark_report_aggregates_only=true", "--benchmark_format=json"], env))
        med = {b["run_name"].split("/")[0]: b["real_time"] / 1e3 for b in gb["benchmarks"]
               if b.get("aggregate_name") == "median"}  # ms → s
        once = {f: last_json(sh([a.bench, "--once", f, path], env)) for f in ("edt_sq", "edt", "erode", "erode_stream")}
        runs = a.scipy_runs[min(idx, len(a.scipy_runs) - 1)]
        sp = [last_json(sh([sys.executable, __file__, "scipy", path, str(a.radius)])) for _ in range(runs)]
        sp_edt = statistics.median(r["edt_seconds"] for r in sp)
        sp_erode = statistics.median(r["edt_seconds"] + r["threshold_seconds"] for r in sp)
        s0 = sp[0]
        it = last_json(sh([itk, path, str(a.threads)])) if itk else None
        sp_peak = s0["maxrss_after"]
        sp_extra = (s0["maxrss_after"] - s0["maxrss_before"] - s0["output_bytes"]) / nvox
        # agreement: Σ distance (float32 vs float64) and the eroded voxel count (must be equal)
        rel = abs(once["edt"]["sum"] - s0["sum"]) / s0["sum"]
        agree_kept = once["erode"]["kept"] == s0["kept"] == once["erode_stream"]["kept"]
        print(f"\n{n}³ ({nvox} voxels), {a.threads} threads, scipy {s0['scipy']} ({runs} run(s)); "
              f"Σ distance rel. diff {rel:.2e}; eroded voxels kept: libct {once['erode']['kept']}, "
              f"streaming {once['erode_stream']['kept']}, scipy {s0['kept']} -> {'EQUAL' if agree_kept else 'DIFFER'}")
        hdr = f"{'function':28s} {'libct s':>9s} {'Mvox/s':>8s} {'peak MB':>8s} {'B/vox*':>7s} " \
              f"{'scipy s':>8s} {'peak MB':>8s} {'B/vox*':>7s} {'speed-up':>9s}"
        print(hdr)
        for name, bm, f, sp_t in (("distance_transform_sq", "BM_DistanceTransformSq", "edt_sq", sp_edt),
                                  ("distance_transform", "BM_DistanceTransform", "edt", sp_edt),
                                  ("erode (r = 4 vox)", "BM_Erode", "erode", sp_erode),
                                  ("Eroder, slabs of 16", "BM_ErodeStreaming", "erode_stream", sp_erode)):
            o = once[f]
            extra = (o["maxrss_after"] - o["maxrss_before"] - o["output_bytes"]) / nvox
            t = med[bm]
            row = (f"{name:28s} {t:9.3f} {nvox / t / 1e6:8.0f} {o['maxrss_after'] / 1e6:8.0f} {extra:7.2f} "
                   f"{sp_t:8.2f} {sp_peak / 1e6:8.0f} {sp_extra:7.2f} {sp_t / t:8.1f}x")
            print(row)
            rows.append((n, name, t, sp_t))
        if it:
            t = med["BM_DistanceTransform"]
            extra = (it["maxrss_after"] - it["maxrss_before"] - it["output_bytes"]) / nvox
            print(f"{'ITK SignedMaurer (float32)':28s} {it['seconds']:9.3f} {nvox / it['seconds'] / 1e6:8.0f} "
                  f"{it['maxrss_after'] / 1e6:8.0f} {extra:7.2f}   -> distance_transform is "
                  f"{it['seconds'] / t:.1f}x faster than ITK")
        print("* B/vox: peak bytes per voxel beyond the input mask and the output (scipy's output is float64)")
        if not agree_kept or rel > 1e-6:
            sys.exit("libct and scipy disagree")
    return rows


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "scipy":
        scipy_once(sys.argv[2], float(sys.argv[3]) if len(sys.argv) > 3 else 4.0)
    elif len(sys.argv) >= 2 and sys.argv[1] == "run":
        run(sys.argv[2:])
    else:
        sys.exit(__doc__)
