#!/usr/bin/env python3
"""How well each contact's gap σ (contacts.csv gap_sd_vox, from the fitted poses' covariance) describes the error of
its gap (gap_vox) against the truth, on scenes with a known gap list.

  gap_calibration.py TRUTH ANALYSIS_DIR [--json OUT]

TRUTH: a scene.json of tests/peers/independent_render.py (its meta.pairs: per particle pair the smallest gap), or a
ct synth truth directory (particles.csv + near_pairs.csv, every arm pair). Found particles are matched to the truth by
centre (nearest within d/2, one to one). Per found contact the truth gap of its pair (ct synth: the truth row whose
contact point is nearest; independent scenes: the pair's smallest gap against the smallest found gap of the pair).
Prints, over the contacts with a truth gap within 1 voxel: n, median |error|, median |z| with z = error / σ (a
Gaussian's median |z| is 0.674), the fraction with |z| ≤ 2 (0.954), and the ⟨Z⟩ range check: the true number of
touching pairs against the sure and possible counts (contacts.hpp kUndecidableSigmas) of the found ones.
Exit 1 on unreadable input."""
import csv, json, math, os, sys

try:
    import numpy as np
except ImportError:  # a python without numpy: Debian's has it
    if __name__ == "__main__" and os.path.realpath(sys.executable) != os.path.realpath("/usr/bin/python3"):
        os.execv("/usr/bin/python3", ["/usr/bin/python3"] + sys.argv)
    raise


def rows(p):
    with open(p, newline="") as f:
        return list(csv.DictReader(f))


def truth_pairs(truth):
    """(centres (n, 3) voxels, d per particle, [(a, b, point or None, gap)] with b = 'wall'/'floor' or an index)."""
    if truth.endswith(".json"):
        sc = json.load(open(truth))
        vox = sc["volume"]["voxel_mm"]
        org = np.array(sc["volume"]["origin_mm"])
        c = np.array([(np.array(p["centre_mm"]) - org) / vox for p in sc["particles"]])
        d = np.array([sc["shapes"][p["shape"]]["d_mm"] / vox for p in sc["particles"]])
        out = [(q["a"], q["b"] if q["b"] in ("wall", "floor") else int(q["b"]), None, q["gap_vox"]) for q in sc["meta"]["pairs"]]
        return c, d, out
    P = rows(os.path.join(truth, "particles.csv"))
    c = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in P])
    sc = json.load(open(os.path.join(truth, "scene.json")))
    d = np.full(len(P), sc["shapes"][0]["d_mm"] / sc["volume"]["voxel_mm"])
    out = []
    for r in rows(os.path.join(truth, "near_pairs.csv")):
        b = r["id_b"]
        b = "wall" if b in ("wall", "-1") else "floor" if b in ("floor", "-2") else int(b)
        out.append((int(r["id_a"]), b, np.array([float(r["x"]), float(r["y"]), float(r["z"])]), float(r["gap_vox"])))
    return c, d, out


def match_found(true_centres, true_d, found_rows):
    """Found particle id → truth index: one to one, nearest first, within half the true diameter."""
    fc = np.array([[float(r["x"]), float(r["y"]), float(r["z"])] for r in found_rows]).reshape(-1, 3)
    cand = []
    for i in range(len(fc)):
        dist = np.linalg.norm(true_centres - fc[i], axis=1)
        for j in np.nonzero(dist < 0.5 * true_d)[0]:
            cand.append((dist[j], int(found_rows[i]["id"]), int(j)))
    cand.sort()
    f2t, used = {}, set()
    for _, i, j in cand:
        if i in f2t or j in used:
            continue
        f2t[i] = j
        used.add(j)
    return f2t


def calibrate(truth, adir):
    """The calibration of one analysis against its truth (see the module's text); raises on unreadable input."""
    tc, td, tp = truth_pairs(truth)
    F = rows(os.path.join(adir, "particles.csv"))
    C = rows(os.path.join(adir, "contacts.csv")) if os.path.exists(os.path.join(adir, "contacts.csv")) else []
    f2t = match_found(tc, td, F)
    used = set(f2t.values())
    by_pair = {}
    for a, b, pt, g in tp:
        key = (a, b) if isinstance(b, str) else (min(a, b), max(a, b))
        by_pair.setdefault(key, []).append((pt, g))
    err, z, pooled = [], [], []
    found_pairs = {}
    for r in C:
        a = f2t.get(int(r["id_a"]))
        b = r["id_b"] if r["id_b"] in ("wall", "floor") else f2t.get(int(r["id_b"]))
        if a is None or b is None:
            continue
        key = (a, b) if isinstance(b, str) else (min(a, b), max(a, b))
        g, s = float(r["gap_vox"]), float(r["gap_sd_vox"])
        found_pairs.setdefault(key, []).append((g, s))
        if key not in by_pair:
            continue
        p = np.array([float(r["x"]), float(r["y"]), float(r["z"])])
        tr = by_pair[key]
        if tr[0][0] is not None:
            pt, gt = min(tr, key=lambda e: np.linalg.norm(e[0] - p))
            if np.linalg.norm(pt - p) > 0.5 * td[a]:
                continue
        else:
            gt = min(e[1] for e in tr)
        if abs(gt) < 1 and s > 0 and math.isfinite(s):
            err.append(g - gt)
            z.append((g - gt) / s)
            pooled.append((g - gt, s, isinstance(key[1], str)))
    out = {"n": len(z)}
    if z:
        az = np.abs(np.array(z))
        out.update({"median_abs_error_vox": float(np.median(np.abs(err))), "median_abs_z": float(np.median(az)),
                    "within_2sigma": float(np.mean(az <= 2)), "median_sd_vox": float(np.median(np.abs(np.array(err)) / az))})
    true_touch = {k for k, v in by_pair.items() if min(e[1] for e in v) <= 0 and not isinstance(k[1], str)
                  and k[0] in used and k[1] in used}
    sure = {k for k, v in found_pairs.items() if not isinstance(k[1], str) and any(g < -2 * s for g, s in v)}
    poss = {k for k, v in found_pairs.items() if not isinstance(k[1], str) and any(g <= 2 * s for g, s in v)}
    called = {k for k in found_pairs if not isinstance(k[1], str)}
    out.update({"true_touching_pairs": len(true_touch), "called_pairs": len(called), "sure_pairs": len(sure),
                "possible_pairs": len(poss), "true_in_range": len(sure) <= len(true_touch) <= len(poss),
                "true_missing_from_possible": len(true_touch - poss), "sure_not_true": len(sure - true_touch)})
    out["pooled"] = pooled  # (error, σ, container) per contact, for a pooled calibration
    return out


def pose_calibration(truth, adir):
    """The fits' own σ (particles.csv centre_sd_vox, orientation_sd_deg: per axis) against their errors: per matched
    particle z = |error| / σ, whose median for a Gaussian error is 1.538 (a χ with 3 degrees of freedom); the
    orientation error is the smallest rotation angle over the hexapod's 24 labellings. Independent scenes only (a
    scene.json with rotations)."""
    sc = json.load(open(truth))
    vox = sc["volume"]["voxel_mm"]
    org = np.array(sc["volume"]["origin_mm"])
    tc = np.array([(np.array(p["centre_mm"]) - org) / vox for p in sc["particles"]])
    td = np.array([sc["shapes"][p["shape"]]["d_mm"] / vox for p in sc["particles"]])
    F = rows(os.path.join(adir, "particles.csv"))
    f2t = match_found(tc, td, F)
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    from score_analyze import angle_deg, proper_signed_permutations  # the hexapod's 24 labellings, as ct score
    sym = proper_signed_permutations()
    cz, oz = [], []
    for r in F:
        if int(r["id"]) not in f2t or "failed" in r["flags"].split("|"):
            continue
        p = sc["particles"][f2t[int(r["id"])]]
        c = np.array([float(r["x"]), float(r["y"]), float(r["z"])])
        if r.get("centre_sd_vox"):
            cz.append(np.linalg.norm(c - tc[f2t[int(r["id"])]]) / float(r["centre_sd_vox"]))
        if r.get("orientation_sd_deg") and "rotation" in p:
            Rf = np.array([float(r["r%d%d" % (i, j)]) for i in range(3) for j in range(3)]).reshape(3, 3)
            Rt = np.array(p["rotation"])
            ang = min(angle_deg(Rf, Rt @ S) for S in sym)
            oz.append(ang / float(r["orientation_sd_deg"]))
    out = {"n_centre": len(cz), "n_orientation": len(oz), "centre_z": cz, "orientation_z": oz}
    if cz:
        out["centre_z_med"] = float(np.median(cz))
    if oz:
        out["orientation_z_med"] = float(np.median(oz))
    return out


def pooled_summary(results):
    """Median |z| and the fraction within 2σ over every contact of several calibrations, by kind."""
    out = {}
    for kind in ("hexapods", "spheres"):
        z = [abs(e / s) for r, k in results if k == kind for e, s, _ in r.get("pooled", [])]
        if z:
            out[kind] = {"n": len(z), "median_abs_z": float(np.median(z)), "within_2sigma": float(np.mean(np.array(z) <= 2))}
    return out


def main():
    if len(sys.argv) < 3:
        print(__doc__)
        return 1
    try:
        out = calibrate(sys.argv[1], sys.argv[2])
    except (OSError, KeyError, ValueError) as e:
        print("gap_calibration: %s" % e, file=sys.stderr)
        return 1
    print(json.dumps({k: v for k, v in out.items() if k != "pooled"}, indent=1))
    if len(sys.argv) > 4 and sys.argv[3] == "--json":
        json.dump(out, open(sys.argv[4], "w"), indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
