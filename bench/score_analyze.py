#!/usr/bin/python3
"""Score a `ct analyze` output against the scene it was rendered from (straight particles: true bends are 0).

    bench/score_analyze.py SCENE.json DIR/particles.csv [--label TEXT]

Each found particle is matched to the nearest true centre (x_vox = (x_mm - origin_mm) / voxel_mm); the orientation
error is the smallest rotation angle between the found matrix and the true one composed with any of the 24 proper
signed permutations (a hexapod's symmetries); bends are scored as |bend| (the scene's arms are straight). Rows
flagged `failed` or `truncated_border` (fragments at the volume faces) are counted, not scored.
Prints one line: label, found/true, centre median/p95/max (voxels), orientation median/p95/max (degrees),
|bend| median/p95/max (degrees).
"""
import csv
import itertools
import json
import sys

import numpy as np


def proper_signed_permutations():
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1, -1), repeat=3):
            m = np.zeros((3, 3))
            for r, (c, s) in enumerate(zip(perm, signs)):
                m[r, c] = s
            if np.linalg.det(m) > 0:
                out.append(m)
    return out


def angle_deg(a, b):
    c = (np.trace(a.T @ b) - 1) / 2
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def pct(v):
    v = np.asarray(v, float)
    if v.size == 0:
        return "-"
    return f"{np.median(v):.4g}/{np.percentile(v, 95):.4g}/{v.max():.4g}"


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    scene = json.load(open(sys.argv[1]))
    label = sys.argv[sys.argv.index("--label") + 1] if "--label" in sys.argv else sys.argv[2]
    org = np.array(scene["volume"]["origin_mm"], float)
    vox = float(scene["volume"]["voxel_mm"])
    true_c = np.array([(np.array(p["centre_mm"]) - org) / vox for p in scene["particles"]])
    true_r = [np.array(p["rotation"], float) for p in scene["particles"]]
    sym = proper_signed_permutations()
    ce, oe, be = [], [], []
    rows = list(csv.DictReader(open(sys.argv[2])))
    skipped = 0
    for r in rows:
        if "failed" in r["flags"] or "truncated_border" in r["flags"]:
            skipped += 1
            continue
        c = np.array([float(r["x"]), float(r["y"]), float(r["z"])])
        i = int(np.argmin(np.linalg.norm(true_c - c, axis=1)))
        ce.append(np.linalg.norm(true_c[i] - c))
        R = np.array([[float(r[f"r{a}{b}"]) for b in range(3)] for a in range(3)])
        oe.append(min(angle_deg(R, true_r[i] @ p) for p in sym))
        be += [abs(float(r[f"bend_{q}"])) for q in range(12) if r.get(f"bend_{q}", "") != ""]
    print(f"{label}: {len(rows) - skipped} scored of {len(true_c)} true ({skipped} fragments); centre {pct(ce)} vox; "
          f"orientation {pct(oe)} deg; |bend| {pct(be)} deg")


if __name__ == "__main__":
    main()
