#!/usr/bin/python3
"""Score a `ct analyze` output against the scene it was rendered from (straight particles: true bends are 0).

    bench/score_analyze.py SCENE.json DIR/particles.csv [--label TEXT] [--p95 nearest]

Each found particle is matched to the nearest true centre (x_vox = (x_mm - origin_mm) / voxel_mm); the orientation
error is the smallest rotation angle between the found matrix and the true one composed with any of the 24 proper
signed permutations (a hexapod's symmetries); bends are scored as |bend| (the scene's arms are straight). Rows
flagged `failed` or `truncated_border` (fragments at the volume faces) are counted, not scored.
Prints one line: label, found/true, centre median/p95/max (voxels), orientation median/p95/max (degrees),
|bend| median/p95/max (degrees); p95 by numpy's linear interpolation, or with `--p95 nearest` by nearest rank
(ceil(0.95 n)-th smallest, the convention of ct::percentiles and `ct score`). When DIR/contacts.csv and the scene's near_pairs.csv (beside SCENE.json) exist, a
second line scores the contacts per particle pair and per particle–wall pair (truth: contact iff the smallest gap of
the pair ≤ 0; floor contacts only when the analysis found the floor): precision / recall / F1 over every pair, F1 without
the pairs at 0 < gap < 1 voxel, false contacts at gap ≥ 1 voxel, how many of the 0 < gap < 1 pairs were called, and F1
by the contact targets' truth (a contact at gap ≤ 0.01 voxel, none at ≥ 0.25, the pairs between not scored).
"""
import os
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


NEAREST_RANK = False


def pct(v):
    v = np.asarray(v, float)
    if v.size == 0:
        return "-"
    if NEAREST_RANK:
        p95 = np.sort(v)[max(0, int(np.ceil(0.95 * v.size)) - 1)]
    else:
        p95 = np.percentile(v, 95)
    return f"{np.median(v):.4g}/{p95:.4g}/{v.max():.4g}"


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    global NEAREST_RANK
    NEAREST_RANK = "--p95" in sys.argv and sys.argv[sys.argv.index("--p95") + 1] == "nearest"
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
    near = os.path.join(os.path.dirname(sys.argv[1]), "near_pairs.csv")
    found_contacts = os.path.join(os.path.dirname(sys.argv[2]), "contacts.csv")
    if os.path.exists(near) and os.path.exists(found_contacts):
        ids = [p["id"] for p in scene["particles"]]
        to_true = {}
        for r in rows:
            c = np.array([float(r["x"]), float(r["y"]), float(r["z"])])
            to_true[r["id"]] = str(ids[int(np.argmin(np.linalg.norm(true_c - c, axis=1)))])

        def key(a, b):
            return (a, b) if b in ("wall", "floor") else tuple(sorted((a, b), key=int))

        gap = {}
        for t in csv.DictReader(open(near)):
            k = key(t["id_a"], t["id_b"])
            gap[k] = min(gap.get(k, np.inf), float(t["gap_vox"]))
        # the floor's contacts count when the analysis found the floor (its report.json's "floor")
        report = os.path.join(os.path.dirname(sys.argv[2]), "report.json")
        floor = os.path.exists(report) and isinstance(json.load(open(report)).get("floor"), dict)
        if not floor:
            gap = {k: g for k, g in gap.items() if k[1] != "floor"}
        called = set()
        for c in csv.DictReader(open(found_contacts)):
            a = to_true[c["id_a"]]
            called.add(key(a, c["id_b"] if c["id_b"] in ("wall", "floor") else to_true[c["id_b"]]))
        truth = {k for k, g in gap.items() if g <= 0}
        tp = len(called & truth)
        fp, fn = len(called - truth), len(truth - called)
        sub = {k for k, g in gap.items() if 0 < g < 1}
        f1 = 2 * tp / max(1, 2 * tp + fp + fn)
        fp_res = len((called - truth) - sub)
        f1_res = 2 * tp / max(1, 2 * tp + fp_res + fn)
        far = sum(1 for k in called if gap.get(k, np.inf) >= 1)
        # the contact targets' truth: a contact at gap <= 0.01 voxel, none at >= 0.25, the pairs between not scored
        touch = {k for k, g in gap.items() if g <= 0.01}
        tp_t = len(called & touch)
        fp_t = sum(1 for k in called if gap.get(k, np.inf) >= 0.25)
        f1_t = 2 * tp_t / max(1, 2 * tp_t + fp_t + len(touch - called))
        print(f"{label} contacts: {len(truth)} true, {len(called)} called: P {tp / max(1, len(called)):.3f} "
              f"R {tp / max(1, len(truth)):.3f} F1 {f1:.3f}; F1 without 0 < gap < 1 {f1_res:.3f}; "
              f"false at gap >= 1: {far}; called at 0 < gap < 1: {len(called & sub)} of {len(sub)}; "
              f"F1 by the target's truth {f1_t:.3f}")


if __name__ == "__main__":
    main()
