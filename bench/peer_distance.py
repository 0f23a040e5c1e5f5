"""EDT and erosion side by side with scipy.ndimage.distance_transform_edt, on the same hexapod mask, in the same run.

Driver (run it with Debian's python, the one that has scipy):
    /usr/bin/python3 bench/peer_distance.py run --bench BUILD/bench/bench_distance [--sizes 256 512]
        [--workdir DIR] [--reps 3] [--threads 2]
  1. `bench_distance --write-npy N DIR/hexapod_mask_N.npy` writes the mask (uint8, C order) once per size;
  2. --reps interleaved rounds, each a fresh process per call: scipy (`peer_distance.py scipy FILE R`:
     distance_transform_edt, then (edt >= R) for the erosion, single-threaded), then each libct function
     (`bench_distance --once FUNC FILE`: one call's wall and CPU time and its ru_maxrss before/after) at 1 thread and at
     --threads, then ITK (below); medians with min–max. The like-for-like ratio is libct at 1 thread against
     scipy (which does not thread); ITK, which threads, is compared at --threads;
  5. when Debian's ITK is installed (apt-get install libinsighttoolkit5-dev; --no-itk skips it), ITK's
     SignedMaurerDistanceMapImageFilter on the same mask, same threads (built once from the source below into
     DIR/itk with cmake). Its inside distances are measured to the object's boundary, a different definition:
     only its time and memory are compared;
  6. checks that both sides agree in every round (Σ of the distances, number of voxels kept by the erosion; exit
     non-zero otherwise) and prints the table. (Google Benchmark timings of the same functions:
     `CT_BENCH_MASK_DIR=DIR bench_distance --benchmark_filter=/512/`.)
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
    t0, c0 = time.perf_counter(), time.process_time()
    d = ndimage.distance_transform_edt(m)
    t1, c1 = time.perf_counter(), time.process_time()
    e = d >= radius_vox
    e &= m.astype(bool)
    t2, c2 = time.perf_counter(), time.process_time()
    after = maxrss_bytes()
    print(json.dumps({"n": int(m.shape[0]), "edt_seconds": t1 - t0, "threshold_seconds": t2 - t1,
                      "edt_cpu_seconds": c1 - c0, "threshold_cpu_seconds": c2 - c1,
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
static double cpu() {
  rusage u{}; getrusage(RUSAGE_SELF, &u);
  return double(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * double(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}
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
  const double c0 = cpu();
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
  const double cpu_secs = cpu() - c0;
  const double after = rss();
  const float* d = dm->GetOutput()->GetBufferPointer();
  double sum = 0;
  for (std::size_t i = 0; i < n; ++i) if (d[i] > 0) sum += d[i];
  std::printf("{\"n\": %lld, \"threads\": %d, \"seconds\": %.4f, \"cpu_seconds\": %.4f, \"maxrss_before\": %.0f, "
              "\"maxrss_after\": %.0f, \"output_bytes\": %.0f, \"sum_inside\": %.17g}\n", nz, threads, secs, cpu_secs,
              before, after, double(n) * 4, sum);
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


def med_range(v):
    return statistics.median(v), min(v), max(v)


def run(args):
    import argparse

    p = argparse.ArgumentParser()
    p.add_argument("--bench", required=True)
    p.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    p.add_argument("--workdir", default="/tmp/ct-bench-distance")
    p.add_argument("--reps", type=int, default=3, help="interleaved rounds per size (each side once per round)")
    p.add_argument("--threads", type=int, default=2, help="libct's second thread count (and ITK's); the first is 1")
    p.add_argument("--radius", type=float, default=4.0, help="must match bench_distance's kRadius (d/3, voxels)")
    p.add_argument("--no-itk", action="store_true")
    a = p.parse_args(args)
    if a.reps < 1:
        sys.exit("peer_distance: --reps must be ≥ 1")
    os.makedirs(a.workdir, exist_ok=True)
    itk = None if a.no_itk else build_itk(a.workdir)
    if not a.no_itk and not itk:
        print("ITK: not installed (apt-get install libinsighttoolkit5-dev) or not built: its row is skipped")
    funcs = ("edt_sq", "edt", "erode", "erode_stream")
    threads = sorted({1, a.threads})
    rows = []
    for n in a.sizes:
        path = os.path.join(a.workdir, f"hexapod_mask_{n}.npy")
        if not os.path.exists(path):
            info = last_json(sh([a.bench, "--write-npy", str(n), path]))
            print(f"mask {n}³ written: foreground {info['foreground']:.4f}", flush=True)
        nvox = n ** 3
        # interleaved rounds: scipy, then every libct function at each thread count, then ITK; a fresh process each
        sp, once, it = [], {(f, t): [] for f in funcs for t in threads}, []
        for rep in range(a.reps):
            sp.append(last_json(sh([sys.executable, __file__, "scipy", path, str(a.radius)])))
            for t in threads:
                env = dict(os.environ, OMP_NUM_THREADS=str(t), OMP_WAIT_POLICY="PASSIVE")
                for f in funcs:
                    once[(f, t)].append(last_json(sh([a.bench, "--once", f, path], env)))
            if itk:
                it.append(last_json(sh([itk, path, str(a.threads)])))
            print(f"{n}³ round {rep + 1}/{a.reps} done", flush=True)
        sp_edt = med_range([r["edt_seconds"] for r in sp])
        sp_erode = med_range([r["edt_seconds"] + r["threshold_seconds"] for r in sp])
        sp_edt_cpu = statistics.median(r["edt_cpu_seconds"] for r in sp)
        sp_erode_cpu = statistics.median(r["edt_cpu_seconds"] + r["threshold_cpu_seconds"] for r in sp)
        s0 = sp[0]
        sp_peak = s0["maxrss_after"]
        sp_extra = (s0["maxrss_after"] - s0["maxrss_before"] - s0["output_bytes"]) / nvox
        # agreement in every round: Σ distance (float32 vs float64) and the eroded voxel count (must be equal)
        rel = max(abs(o["sum"] - s["sum"]) / s["sum"] for t in threads for o, s in zip(once[("edt", t)], sp))
        kept = {o["kept"] for t in threads for f in ("erode", "erode_stream") for o in once[(f, t)]} | \
               {s["kept"] for s in sp}
        agree_kept = len(kept) == 1
        print(f"\n{n}³ ({nvox} voxels), {a.reps} interleaved rounds, scipy {s0['scipy']} (1 thread); "
              f"Σ distance rel. diff ≤ {rel:.2e}; eroded voxels kept: {sorted(kept)} -> "
              f"{'EQUAL' if agree_kept else 'DIFFER'}")
        print("wall s: median (min–max); CPU s: median of user + system over all threads")
        print(f"{'function':24s} {'libct 1 thread wall s':>22s} {'CPU s':>6s} {'libct %d threads wall s' % a.threads:>23s} "
              f"{'CPU s':>6s} {'peak MB':>8s} {'B/vox*':>7s} {'scipy wall s':>22s} {'CPU s':>6s} {'peak MB':>8s} "
              f"{'B/vox*':>7s} {'1 vs 1':>7s} {'CPU 1:1':>7s}")
        for name, f, sp_t, sp_c in (("distance_transform_sq", "edt_sq", sp_edt, sp_edt_cpu),
                                    ("distance_transform", "edt", sp_edt, sp_edt_cpu),
                                    ("erode (r = 4 vox)", "erode", sp_erode, sp_erode_cpu),
                                    ("Eroder, slabs of 16", "erode_stream", sp_erode, sp_erode_cpu)):
            t1 = med_range([o["seconds"] for o in once[(f, 1)]])
            tn = med_range([o["seconds"] for o in once[(f, threads[-1])]])
            c1 = statistics.median(o["cpu_seconds"] for o in once[(f, 1)])
            cn = statistics.median(o["cpu_seconds"] for o in once[(f, threads[-1])])
            o = once[(f, 1)][0]
            extra = (o["maxrss_after"] - o["maxrss_before"] - o["output_bytes"]) / nvox
            cell = lambda m: f"{m[0]:.3f} ({m[1]:.3f}–{m[2]:.3f})"
            print(f"{name:24s} {cell(t1):>22s} {c1:6.3f} {cell(tn):>23s} {cn:6.3f} {o['maxrss_after'] / 1e6:8.0f} "
                  f"{extra:7.2f} {cell(sp_t):>22s} {sp_c:6.3f} {sp_peak / 1e6:8.0f} {sp_extra:7.2f} "
                  f"{sp_t[0] / t1[0]:6.1f}x {sp_c / c1:6.1f}x")
            rows.append((n, name, t1[0], tn[0], sp_t[0]))
        if it:
            ti = med_range([r["seconds"] for r in it])
            ci = statistics.median(r["cpu_seconds"] for r in it)
            tn = statistics.median(o["seconds"] for o in once[("edt", threads[-1])])
            extra = (it[0]["maxrss_after"] - it[0]["maxrss_before"] - it[0]["output_bytes"]) / nvox
            print(f"{'ITK SignedMaurer':24s} {ti[0]:.3f} ({ti[1]:.3f}–{ti[2]:.3f}) s wall, {ci:.3f} s CPU at {a.threads} threads, "
                  f"{it[0]['maxrss_after'] / 1e6:.0f} MB, {extra:.2f} B/vox -> distance_transform at the same "
                  f"threads is {ti[0] / tn:.1f}x faster")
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
