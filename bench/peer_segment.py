#!/usr/bin/python3
"""Peer side of bench/run_segment.sh: the segmentation a user would script with scikit-image and scipy, end to end
on one 16-bit raw volume, in one process run per repetition:

  read (numpy.fromfile) → Otsu (skimage.filters.threshold_otsu; foreground = value > t) → erosion "keep the voxels
  at distance ≥ r from the background" (scipy.ndimage.distance_transform_edt(foreground) >= r) → 26-connected
  components (scipy.ndimage.label) → components below MIN voxels dropped (numpy.bincount)

  peer_segment.py VOLUME.raw NZ NY NX R_VOX MIN_VOXELS

Prints one JSON line: threshold, foreground and core voxel counts, components kept, wall and CPU seconds per step
and in total, and the process's peak RSS. Debian's /usr/bin/python3 (numpy 1.24, scipy 1.10, skimage 0.19): all of
them single-threaded here.
"""
import json
import resource
import sys
import time

import numpy as np
import scipy.ndimage as ndi
from skimage.filters import threshold_otsu


def main():
    if len(sys.argv) != 7:
        print(__doc__, file=sys.stderr)
        return 2
    path = sys.argv[1]
    nz, ny, nx = (int(v) for v in sys.argv[2:5])
    r_vox, min_voxels = float(sys.argv[5]), int(sys.argv[6])
    steps, t_all, c_all = {}, time.perf_counter(), time.process_time()

    def step(name, f):
        t0, c0 = time.perf_counter(), time.process_time()
        out = f()
        steps[name] = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0}
        return out

    vol = step("read", lambda: np.fromfile(path, dtype="<u2").reshape(nz, ny, nx))
    t = step("otsu", lambda: int(threshold_otsu(vol)))
    fg = step("binarize", lambda: vol > t)
    core = step("erode", lambda: ndi.distance_transform_edt(fg) >= r_vox)
    lab, n = step("label", lambda: ndi.label(core, ndi.generate_binary_structure(3, 3)))
    sizes = step("specks", lambda: np.bincount(lab.ravel())[1:])
    kept = int(np.count_nonzero(sizes >= min_voxels))
    print(json.dumps({"threshold": t, "foreground_voxels": int(np.count_nonzero(fg)),
                      "core_voxels": int(np.count_nonzero(core)), "components": kept,
                      "wall_s": time.perf_counter() - t_all, "cpu_s": time.process_time() - c_all,
                      "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024, "steps": steps}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
