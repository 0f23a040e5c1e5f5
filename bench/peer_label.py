#!/usr/bin/python3
"""Peer side of bench_label: scipy.ndimage.label on the mask bench_label wrote, in the same run.

  peer_label.py time MASK.npy CONN REPS   one JSON line: median wall and CPU time of REPS calls, component count
  peer_label.py rss  MASK.npy CONN        one JSON line: RSS before the call and peak RSS (one call, this process)

CONN is 6, 18 or 26 (generate_binary_structure(3, 1 / 2 / 3)); the output is scipy's default int32 label volume.
Run with Debian's /usr/bin/python3 (numpy 1.24, scipy 1.10), the same interpreter the tests use.
"""
import json
import resource
import statistics
import sys
import time

import numpy as np
import scipy
import scipy.ndimage as ndi

RANK = {6: 1, 18: 2, 26: 3}


def current_rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize()


def main():
    mode, path, conn = sys.argv[1], sys.argv[2], int(sys.argv[3])
    mask = np.load(path) != 0
    structure = ndi.generate_binary_structure(3, RANK[conn])
    if mode == "time":
        reps = int(sys.argv[4])
        times, cpus, n = [], [], 0
        for _ in range(reps):
            t0, c0 = time.perf_counter(), time.process_time()
            _, n = ndi.label(mask, structure)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        print(json.dumps({"conn": conn, "n": int(n), "median_s": statistics.median(times),
                          "median_cpu_s": statistics.median(cpus), "times_s": times, "scipy": scipy.__version__}))
    elif mode == "rss":
        before = current_rss_bytes()
        _, n = ndi.label(mask, structure)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        print(json.dumps({"conn": conn, "n": int(n), "rss_before": before, "peak_rss": peak}))
    else:
        sys.exit(f"unknown mode {mode!r} (expected time or rss)")


if __name__ == "__main__":
    main()
