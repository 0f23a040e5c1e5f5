#!/usr/bin/env python3
"""The per-stage table of bench/run_limits.sh: each stage of the paper-scale `ct analyze` against the machine's
limits for it, from the files that script leaves in WORK_DIR/limits:

  dd.txt                     `dd bs=64M` of the scan, page cache cold and warm (GB/s)
  memory.txt                 bench_memory (STREAM-like read / write / copy, 2 threads)
  erode_in_cache.json        bench_distance BM_Erode/64 at 1 thread (the erosion's arithmetic, mask in L2)
  analyze_{cold,warm}_R/     report.json of each `ct analyze` run (wall, CPU and bytes read per stage)

Floors (the least time the stage could take on this machine, each from one resource alone):
  read     the bytes the stage read from the file over dd's bandwidth (cold: from disk; warm: from the page cache)
  memory   the bytes it must move at least over the 2-thread STREAM bandwidth: every byte read is copied once out
           of the page cache (a read and a write), plus what it writes: binarize+erode its 1-byte core mask per voxel,
           pose its crops' two 1-byte masks per crop voxel and pass
  compute  binarize+erode only: the erosion kernel's time per voxel with its mask in cache, over 2 threads
The ratio is the stage's median warm wall time over the largest floor.
    python3 bench/limits_table.py WORK_DIR/limits
"""
import glob
import json
import os
import re
import statistics
import sys


def gbs_of_dd(line):
    m = re.search(r"(\d+) bytes .* copied, ([\d.]+) s", line)
    return int(m.group(1)) / float(m.group(2)) / 1e9


def main(d):
    dd = {"cold": [], "warm": []}
    for line in open(os.path.join(d, "dd.txt")):
        kind, rest = line.split(" ", 1)
        dd[kind].append(gbs_of_dd(rest))
    bw = {}
    for line in open(os.path.join(d, "memory.txt")):
        parts = line.split()
        if parts and parts[0] in ("read", "write", "copy", "triad", "touch"):
            bw[parts[0]] = float(parts[3])  # the 2-thread median
    bench = json.load(open(os.path.join(d, "erode_in_cache.json")))
    erode = [b for b in bench["benchmarks"] if b.get("aggregate_name") == "median"]
    if not erode:
        sys.exit("erode_in_cache.json: no median aggregate")
    erode_ns_per_voxel = 1e9 / erode[0]["items_per_second"]

    runs = {"cold": [], "warm": []}
    for path in sorted(glob.glob(os.path.join(d, "analyze_*_*/report.json"))):
        kind = os.path.basename(os.path.dirname(path)).split("_")[1]
        runs[kind].append(json.load(open(path)))
    if not runs["warm"]:
        sys.exit("no warm run in " + d)
    first = runs["warm"][0]
    n_vox = 1
    for e in first["input"]["shape_zyx"]:
        n_vox *= e
    n_particles = int(first["particles"])

    def stage_values(kind, name, key):
        out = []
        for r in runs[kind]:
            for s in r["report"]["stages"]:
                if s["stage"] == name and s["ran"]:
                    out.append(s.get(key, 0.0))
        return out

    med = lambda v: statistics.median(v) if v else float("nan")
    cold_bw, warm_bw, copy_bw, write_bw = med(dd["cold"]), med(dd["warm"]), bw["copy"], bw["write"]
    print("read bandwidth of the scan (dd bs=64M): cold %.2f GB/s, warm %.2f GB/s; memory (2 threads): read %.1f, "
          "write %.1f, copy %.1f GB/s; erosion in cache %.2f ns/voxel (1 thread)"
          % (cold_bw, warm_bw, bw["read"], write_bw, copy_bw, erode_ns_per_voxel))
    print("%d voxels, %d particles; %d cold and %d warm runs" % (n_vox, n_particles, len(runs["cold"]), len(runs["warm"])))
    print()
    print("| stage | read GB | wall cold s | wall warm s | CPU s (warm) | cores busy | read floor cold / warm s "
          "| memory floor s | compute floor s | warm / floor |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    totals = [0.0] * 4
    for s in first["report"]["stages"]:
        if not s["ran"]:
            continue
        name = s["stage"]
        read = med(stage_values("warm", name, "read_bytes"))
        wc, ww = med(stage_values("cold", name, "wall_s")), med(stage_values("warm", name, "wall_s"))
        cpu = med(stage_values("warm", name, "cpu_s"))
        if ww < 0.05:
            continue
        written = 0.0
        if name == "binarize+erode":
            written = n_vox
        if name.startswith("pose"):
            m = re.search(r"crops ([\d.e+]+) voxels a pass", s["note"])
            passes = 2 if "second pass" in s["note"] else 1
            written = 2.0 * float(m.group(1)) * passes if m else 0.0
        rf_cold, rf_warm = read / 1e9 / cold_bw, read / 1e9 / warm_bw
        mf = 2.0 * read / 1e9 / copy_bw + written / 1e9 / write_bw
        cf = n_vox * erode_ns_per_voxel * 1e-9 / 2 if name == "binarize+erode" else float("nan")
        floor = max(rf_warm, mf, cf if cf == cf else 0.0)
        totals = [totals[0] + wc, totals[1] + ww, totals[2] + cpu, totals[3] + floor]
        cell = lambda x: "–" if x != x else ("%.2f" % x)
        print("| %s | %.2f | %s | %s | %s | %.2f | %s / %s | %s | %s | %s |"
              % (name, read / 1e9, cell(wc), cell(ww), cell(cpu), cpu / ww if ww > 0 else 0, cell(rf_cold),
                 cell(rf_warm), cell(mf), cell(cf), ("%.0f×" % (ww / floor)) if floor > 0 else "–"))
    print("| **all stages** | %.2f | %.1f | %.1f | %.1f | | %.1f / %.1f | | | %.0f× |"
          % (med([r["report"].get("total_read_bytes", 0) for r in runs["warm"]]) / 1e9, totals[0], totals[1],
             totals[2], med([r["report"].get("total_read_bytes", 0) for r in runs["warm"]]) / 1e9 / cold_bw,
             med([r["report"].get("total_read_bytes", 0) for r in runs["warm"]]) / 1e9 / warm_bw,
             totals[1] / totals[3]))
    for s in first["report"]["stages"]:
        if s["ran"] and s["stage"].startswith("pose"):
            m = re.search(r"crops ([\d.e+]+) voxels a pass \(a box's median ([\d.e+]+)\)", s["note"])
            cpu = med(stage_values("warm", s["stage"], "cpu_s"))
            d_vox = first["parameters"]["d_mm"] / first["input"]["voxel_mm_zyx"][2]
            print()
            print("pose: %.3f CPU s per particle (d = %.1f voxels: %.2f µs per d³ voxel)%s"
                  % (cpu / n_particles, d_vox, cpu / n_particles / d_vox ** 3 * 1e6,
                     ("; crops %.3g voxels a pass, a box's median %.3g: %.1f ns per crop voxel and pass"
                      % (float(m.group(1)), float(m.group(2)), cpu / (2 * float(m.group(1))) * 1e9)) if m else ""))


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    main(sys.argv[1])
