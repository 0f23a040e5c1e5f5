#!/usr/bin/python3
"""Peer side of bench_skeleton: skimage.morphology.skeletonize_3d on the mask bench_skeleton wrote, same run.

  peer_skeleton.py time MASK.npy REPS OUT.npy   one JSON line: median wall and CPU time of REPS calls, skeleton
                                                voxel count; the skeleton (0/1 uint8) is saved to OUT.npy
  peer_skeleton.py rss  MASK.npy                one JSON line: RSS before the call and peak RSS (one call)

Run with Debian's /usr/bin/python3 (numpy 1.24, scikit-image 0.19.3), the same interpreter the tests use.
"""
import json
import resource
import statistics
import sys
import time

import numpy as np
import skimage
from skimage.morphology import skeletonize_3d


def current_rss_bytes():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize()


def main():
    mode, path = sys.argv[1], sys.argv[2]
    mask = np.load(path)
    if mode == "time":
        reps, out = int(sys.argv[3]), sys.argv[4]
        times, cpus, sk = [], [], None
        for _ in range(reps):
            t0, c0 = time.perf_counter(), time.process_time()
            sk = skeletonize_3d(mask)
            times.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        sk = (sk != 0).astype(np.uint8)
        np.save(out, sk)
        print(json.dumps({"n": int(sk.sum()), "median_s": statistics.median(times),
                          "median_cpu_s": statistics.median(cpus), "times_s": times,
                          "skimage": skimage.__version__}))
    elif mode == "rss":
        before = current_rss_bytes()
        sk = skeletonize_3d(mask)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        print(json.dumps({"n": int((sk != 0).sum()), "rss_before": before, "peak_rss": peak}))
    else:
        sys.exit(f"unknown mode {mode!r} (expected time or rss)")


if __name__ == "__main__":
    main()
