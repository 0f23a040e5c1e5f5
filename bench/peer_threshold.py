"""scikit-image's Otsu on the benchmark volume written by `bench_threshold --write-npy N FILE`: median of 5 runs."""
import sys, time, statistics
import numpy as np
from skimage.filters import threshold_otsu

v = np.load(sys.argv[1])
times = []
for _ in range(5):
    t0 = time.perf_counter(); t = threshold_otsu(v); times.append(time.perf_counter() - t0)
print(f"skimage threshold_otsu {v.shape}: t = {int(t)}, median {statistics.median(times)*1e3:.1f} ms")
