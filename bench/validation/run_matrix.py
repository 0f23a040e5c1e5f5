#!/usr/bin/python3
"""The validation matrix: scenes rendered by the independent renderer (tests/peers/independent_render.py, which shares
no code with libct's `ct synth`), analysed by `ct analyze` with its defaults and scored by `ct score`.

    python3 bench/validation/run_matrix.py --ct build/apps/ct --set tuning|heldout --out DIR [--quick]
        [--only NAME,NAME] [--nice N] [--clean]

For each scene of the set: render into DIR/<name>/scene/, `ct analyze scene/volume.raw --out DIR/<name>/analysis
--d-mm D --L-mm L` (spheres L = d; polydisperse spheres the nominal d), `ct score scene/scene.json analysis --json
DIR/<name>/score.json`. Writes DIR/matrix.csv (one row per scene), DIR/matrix.md (a markdown table) and DIR/matrix.png
(recall and contact F1 against CNR and against the container fraction). Exits 1 when any render / analyze / score
failed (each failure is printed and recorded in the row's `error`), 0 otherwise.

The two sets differ in seeds (tuning 1–27, held-out 101–116) and in parameter values (container fraction tuning 0.4 /
1.0 / 1.4, held-out 0.3 / 0.6 / 1.2 / 1.5; CNR 4 / 8 / 20 vs 2.5 / 3 / 5 / 10 / 30; d 10 / 12 vs 10.5 / 11 voxels;
PSFs, correlation lengths, artefact amplitudes and FBP settings likewise), so that what is tuned on one is tested on
the other. `--quick` runs 6 scenes of the set (incl. one FBP scene).

Columns: size_med / size_p95 the |fitted d − true d| of the particles whose d was fitted (`ct score`'s size_d_vox:
spheres, hexapods with their own size); contact P / R / F1 as `ct score` reports them (all pairs: particle–particle,
particle–wall and, when the floor was found, particle–floor; `f1_resolved` leaves out the truth pairs at 0 < gap < 1
voxel; `contact_f1_target` scores by the targets' truth: a contact at gap ≤ 0.01 voxel, none at ≥ 0.25, the pairs
between not scored), the floor's alone (ct score's
`floor_contacts`), and a breakdown computed here from the same files (pp_*, wall_*: found centres matched one-to-one to
the true ones within d/2, nearest first; truth = the scene's pair gaps ≤ 0, as recomputed by the renderer).
"""
import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import time

try:
    import numpy as np
except ImportError:
    if os.path.exists("/usr/bin/python3") and os.path.realpath(sys.executable) != os.path.realpath("/usr/bin/python3"):
        os.execv("/usr/bin/python3", ["/usr/bin/python3"] + sys.argv)
    raise

HERE = os.path.dirname(os.path.abspath(__file__))
RENDERER = os.path.normpath(os.path.join(HERE, "..", "..", "tests", "peers", "independent_render.py"))
sys.path.insert(0, HERE)
import gap_calibration  # noqa: E402

D_MM = 3.0


def scene(name, seed, kind="spheres", n=None, d_vox=12.0, alpha=3.3, d_spread=0.0, cf=1.0, cnr=8.0, corr=0.0,
          psf="gaussian", sigma=1.0, cupping=0.0, drift=0.0, rings=0.0, poisson=False, fbp=0, dose=1e4,
          gain_sd=0.0, bh=0.0, quick=False):
    if n is None:
        n = 40 if kind == "spheres" else (24 if alpha < 5 else 10)
    return dict(name=name, seed=seed, kind=kind, n=n, d_vox=d_vox, alpha=(alpha if kind == "hexapods" else 1.0),
                d_spread=d_spread, cf=cf, cnr=cnr, corr=corr, psf=psf, sigma=sigma, cupping=cupping, drift=drift,
                rings=rings, poisson=poisson, fbp=fbp, dose=dose, gain_sd=gain_sd, bh=bh, quick=quick)


def tuning_set():
    S = scene
    return [
        S("t1-sph-base", 1, cf=1.0, cnr=8, quick=True),
        S("t2-sph-poly-cf0.4", 2, d_spread=0.25, cf=0.4, cnr=20, quick=True),
        S("t3-sph-cf1.4-cnr4-corr-box1.5", 3, d_vox=10, cf=1.4, cnr=4, corr=1.0, psf="box", sigma=1.5),
        S("t4-hex-base", 4, kind="hexapods", d_vox=10, cf=1.0, cnr=8, quick=True),
        S("t5-hex-cf0.4-corr-2g0.5", 5, kind="hexapods", d_vox=12, cf=0.4, cnr=20, corr=1.0, psf="twogauss",
          sigma=0.5, quick=True),
        S("t6-hex-cf1.4-cup-drift", 6, kind="hexapods", d_vox=10, cf=1.4, cnr=8, cupping=0.1, drift=0.1, quick=True),
        S("t7-sph-poly-rings-poisson", 7, d_spread=0.25, cf=1.0, cnr=8, rings=0.05, poisson=True),
        S("t8-sph-fbp", 8, n=20, d_vox=10, cf=1.0, fbp=180, dose=300, quick=True),
        S("t9-hex-a10", 9, kind="hexapods", alpha=10, d_vox=8, cf=1.0, cnr=20),
        # added after the first held-out run showed these conditions failing (other seeds and values than there)
        S("t10-hex-cf0.35", 10, kind="hexapods", d_vox=12, cf=0.35, cnr=12),
        S("t11-hex-a10-cf0.5", 11, kind="hexapods", alpha=10, d_vox=8, cf=0.5, cnr=12),
        S("t12-sph-cf1.4-cnr3", 12, d_vox=11, cf=1.4, cnr=3),
        S("t13-hex-cnr3.5-corr-g1.2", 13, kind="hexapods", d_vox=11, cf=1.0, cnr=3.5, corr=1.0, sigma=1.2),
        S("t14-hex-a10-cf0.7", 14, kind="hexapods", alpha=10, d_vox=8, cf=0.7, cnr=10),
        S("t15-hex-a10-cf0.7", 15, kind="hexapods", alpha=10, d_vox=8, cf=0.7, cnr=10),
        S("t16-hex-cf0.3-d11", 16, kind="hexapods", d_vox=11, cf=0.3, cnr=10),
        S("t17-hex-cf0.3-d11", 17, kind="hexapods", d_vox=11, cf=0.3, cnr=10),
        # the low-CNR scenes the denoising threshold was chosen on
        S("t18-sph-cnr3", 18, n=30, cnr=3),
        S("t19-sph-cnr2.5", 19, n=30, cnr=2.5),
        S("t20-hex-cnr3", 20, kind="hexapods", n=16, cnr=3),
        S("t21-hex-cnr2.5", 21, kind="hexapods", n=16, cnr=2.5),
        # sharp PSFs at a CNR of 4.5-6, where noise holes break thin cores into specks (added after held-out h107)
        S("t22-hex-cf1.4-cnr4.5-lor0.7", 22, kind="hexapods", d_vox=10, cf=1.4, cnr=4.5, psf="lorentzian",
          sigma=0.7),
        S("t23-hex-cf0.4-cnr6-box0.6", 23, kind="hexapods", d_vox=12, cf=0.4, cnr=6, psf="box", sigma=0.6),
        S("t24-sph-cnr4.5-lor0.6", 24, d_vox=10, cf=1.0, cnr=4.5, psf="lorentzian", sigma=0.6),
        # a faint container under correlated noise and a wide PSF at a CNR of 3.5 (added after held-out h113)
        S("t25-hex-cf0.9-cnr3.5-corr1.2-box1.3", 25, kind="hexapods", d_vox=10, cf=0.9, cnr=3.5, corr=1.2,
          psf="box", sigma=1.3),
        S("t26-sph-cf0.8-cnr3-corr0.8-g1.3", 26, d_vox=12, cf=0.8, cnr=3, corr=0.8, sigma=1.3),
        # polydisperse hexapods (issue 14 item 1: d spread ±25 %, α kept)
        S("t27-hex-poly0.25", 27, kind="hexapods", d_vox=11, d_spread=0.25, cf=1.0, cnr=10),
    ]


def heldout_set():
    S = scene
    return [
        S("h101-sph-cf0.3", 101, d_vox=11, cf=0.3, cnr=10, quick=True),
        S("h102-sph-poly-cf0.6-cnr5-corr-lor1.0", 102, d_vox=11, d_spread=0.25, cf=0.6, cnr=5, corr=0.7,
          psf="lorentzian", sigma=1.0, quick=True),
        S("h103-sph-poly-cf1.2-cnr30-box0.5", 103, d_vox=10.5, d_spread=0.25, cf=1.2, cnr=30, psf="box", sigma=0.5),
        S("h104-sph-cf1.5-cnr2.5", 104, d_vox=11, cf=1.5, cnr=2.5),
        S("h105-hex-cf0.3", 105, kind="hexapods", d_vox=11, cf=0.3, cnr=10, quick=True),
        S("h106-hex-cf0.6-cnr30-corr-2g1.5", 106, kind="hexapods", d_vox=10.5, cf=0.6, cnr=30, corr=1.5,
          psf="twogauss", sigma=1.5),
        S("h107-hex-cf1.2-cnr5-lor0.5", 107, kind="hexapods", d_vox=11, cf=1.2, cnr=5, psf="lorentzian", sigma=0.5,
          quick=True),
        S("h108-hex-cf1.5-cup-drift-rings", 108, kind="hexapods", d_vox=10.5, cf=1.5, cnr=10, cupping=0.15,
          drift=0.2, rings=0.08, quick=True),
        S("h109-sph-poly-poisson-g1.5-rings-cup", 109, d_vox=11, d_spread=0.2, cf=1.2, cnr=10, poisson=True,
          psf="gaussian", sigma=1.5, rings=0.08, cupping=0.15),
        S("h110-sph-fbp-lowdose-gain-bh", 110, n=20, d_vox=10.5, cf=0.6, fbp=240, dose=100, gain_sd=0.01, bh=0.05,
          quick=True),
        S("h111-hex-fbp", 111, kind="hexapods", n=12, d_vox=10, cf=1.2, fbp=180, dose=200),
        S("h112-hex-a10-cf0.6", 112, kind="hexapods", alpha=10, d_vox=8, cf=0.6, cnr=10),
        S("h113-hex-cnr3-corr-box1.5", 113, kind="hexapods", d_vox=11, cf=1.0, cnr=3, corr=1.0, psf="box",
          sigma=1.5),
        # long thin arms in denser packings (added with the junction-seed refit, not looked at before it was fixed)
        S("h114-hex-a10-cf1.3-cnr8", 114, kind="hexapods", n=12, alpha=10, d_vox=8, cf=1.3, cnr=8),
        S("h115-hex-a8-d9-cf0.8", 115, kind="hexapods", n=12, alpha=8, d_vox=9, cf=0.8, cnr=12),
        S("h116-hex-poly0.2-cf0.6-cnr8", 116, kind="hexapods", d_vox=11.5, d_spread=0.2, cf=0.6, cnr=8),
    ]


def render_args(sc, out):
    v = D_MM / sc["d_vox"]
    args = ["--out", out, "--kind", sc["kind"], "--n", str(sc["n"]), "--d-mm", str(D_MM), "--voxel-mm", "%.10g" % v,
            "--seed", str(sc["seed"]), "--container-fraction", str(sc["cf"]), "--psf", sc["psf"],
            "--psf-sigma-vox", str(sc["sigma"]), "--quiet"]
    if sc["kind"] == "hexapods":
        args += ["--alpha", str(sc["alpha"])]
        if sc["alpha"] >= 5:   # long arms: a narrower tube than the default 1.25 L keeps the volume small
            args += ["--tube-inner-mm", "%.6g" % (0.62 * sc["alpha"] * D_MM)]
    if sc["d_spread"]:
        args += ["--d-spread", str(sc["d_spread"])]
    if sc["fbp"]:
        args += ["--fbp", str(sc["fbp"]), "--dose", str(sc["dose"]), "--gain-sd", str(sc["gain_sd"]),
                 "--beam-hardening", str(sc["bh"])]
    else:
        args += ["--cnr", str(sc["cnr"]), "--noise-corr-vox", str(sc["corr"])]
        if sc["poisson"]:
            args += ["--poisson"]
    for k in ("cupping", "drift", "rings"):
        if sc[k]:
            args += ["--" + k, str(sc[k])]
    return args


def artefacts(sc):
    parts = [("%s%g" % (k, sc[k])) for k in ("cupping", "drift", "rings") if sc[k]]
    if sc["poisson"]:
        parts.append("poisson")
    if sc["fbp"]:
        if sc["gain_sd"]:
            parts.append("gain%g" % sc["gain_sd"])
        if sc["bh"]:
            parts.append("bh%g" % sc["bh"])
    return "+".join(parts) or "none"


def run(cmd, log, nice):
    if nice:
        cmd = ["nice", "-n", str(nice)] + cmd
    t = time.time()
    with open(log, "w") as f:
        p = subprocess.run(cmd, stdout=f, stderr=subprocess.STDOUT)
    return p.returncode, time.time() - t


def read_csv(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def prf(tp, fp, fn):
    p = tp / (tp + fp) if tp + fp else float("nan")
    r = tp / (tp + fn) if tp + fn else float("nan")
    f1 = 2 * tp / (2 * tp + fp + fn) if (2 * tp + fp + fn) else float("nan")
    return p, r, f1


def breakdown(scene_json, analysis_dir, floor_found):
    """Contact P/R/F1 per kind (pp, wall, floor) from the same files, own matching."""
    sc = json.load(open(scene_json))
    true_c, d_true, _ = gap_calibration.truth_pairs(scene_json)
    f2t = gap_calibration.match_found(true_c, d_true, read_csv(os.path.join(analysis_dir, "particles.csv")))
    truth = {"pp": set(), "wall": set(), "floor": set()}
    for q in sc["meta"]["pairs"]:
        if q["gap_vox"] <= 0:
            if q["b"] == "wall":
                truth["wall"].add(q["a"])
            elif q["b"] == "floor":
                truth["floor"].add(q["a"])
            else:
                truth["pp"].add((min(q["a"], q["b"]), max(q["a"], q["b"])))
    called = {"pp": set(), "wall": set(), "floor": set()}
    false_unmatched = {"pp": 0, "wall": 0, "floor": 0}
    cpath = os.path.join(analysis_dir, "contacts.csv")
    for r in (read_csv(cpath) if os.path.exists(cpath) else []):
        a = f2t.get(int(r["id_a"]))
        if r["id_b"] in ("wall", "floor"):
            k = r["id_b"]
            if a is None:
                false_unmatched[k] += 1
            else:
                called[k].add(a)
        else:
            b = f2t.get(int(r["id_b"]))
            if a is None or b is None:
                false_unmatched["pp"] += 1
            else:
                called["pp"].add((min(a, b), max(a, b)))
    out = {}
    for k in ("pp", "wall", "floor"):
        if k == "floor" and not floor_found:
            out.update({"floor_p_own": "", "floor_r_own": "", "floor_f1_own": ""})
            continue
        tp = len(called[k] & truth[k])
        fp = len(called[k] - truth[k]) + false_unmatched[k]
        fn = len(truth[k] - called[k])
        p, r, f1 = prf(tp, fp, fn)
        out.update({"%s_true" % k: len(truth[k]), "%s_p_own" % k: p, "%s_r_own" % k: r, "%s_f1_own" % k: f1})
    return out


COLUMNS = ["set", "name", "seed", "kind", "n", "alpha", "d_vox", "d_spread", "container_fraction", "cnr",
           "cnr_measured", "noise_corr", "psf", "psf_sigma", "psf_measured", "psf_measured_sd", "artefacts", "fbp_views", "fbp_dose", "shape",
           "render_s", "recall", "precision", "false", "missed", "centre_med", "centre_p95", "orient_med",
           "orient_p95", "bend_med", "bend_p95", "size_med", "size_p95", "tube_found", "floor_found", "contact_true", "contact_p",
           "contact_r", "contact_f1", "contact_f1_resolved", "contact_f1_target", "contact_false_far", "floor_p", "floor_r", "floor_f1",
           "pp_true", "pp_p_own", "pp_r_own", "pp_f1_own", "wall_true", "wall_p_own", "wall_r_own", "wall_f1_own",
           "floor_true", "floor_p_own", "floor_r_own", "floor_f1_own", "gap_n", "gap_err_med", "gap_z_med", "gap_in_2sd",
           "pairs_true", "pairs_sure", "pairs_possible", "pairs_called", "pairs_sure_false", "centre_z_med",
           "orient_z_med", "wall_s", "analyze_s", "error"]


def fmt(v, nd=3):
    if isinstance(v, float):
        if math.isnan(v):
            return ""
        return ("%." + str(nd) + "f") % v
    return str(v)


def one_scene(sc, set_name, args):
    base = os.path.join(args.out, sc["name"])
    sdir, adir = os.path.join(base, "scene"), os.path.join(base, "analysis")
    os.makedirs(base, exist_ok=True)
    row = {c: "" for c in COLUMNS}
    row.update({"set": set_name, "name": sc["name"], "seed": sc["seed"], "kind": sc["kind"], "n": sc["n"],
                "alpha": sc["alpha"], "d_vox": sc["d_vox"], "d_spread": sc["d_spread"], "container_fraction": sc["cf"],
                "cnr": ("" if sc["fbp"] else sc["cnr"]), "noise_corr": ("" if sc["fbp"] else sc["corr"]),
                "psf": sc["psf"], "psf_sigma": sc["sigma"], "artefacts": artefacts(sc),
                "fbp_views": sc["fbp"] or "", "fbp_dose": (sc["dose"] if sc["fbp"] else "")})
    rc, t = run([sys.executable, RENDERER] + render_args(sc, sdir), os.path.join(base, "render.log"), args.nice)
    row["render_s"] = round(t, 1)
    if rc != 0:
        row["error"] = "render failed (rc %d, %s)" % (rc, os.path.join(base, "render.log"))
        return row
    meta = json.load(open(os.path.join(sdir, "scene.json")))["meta"]
    row["cnr_measured"] = round(meta["measured"].get("cnr", float("nan")), 2)
    row["shape"] = "x".join(map(str, json.load(open(os.path.join(sdir, "volume.raw.json")))["shape"]))
    d_mm = D_MM
    L_mm = D_MM * sc["alpha"] if sc["kind"] == "hexapods" else D_MM
    if os.path.isdir(adir):
        shutil.rmtree(adir)
    rc, t = run([args.ct, "analyze", os.path.join(sdir, "volume.raw"), "--out", adir, "--d-mm", "%.10g" % d_mm,
                 "--L-mm", "%.10g" % L_mm] + list(getattr(args, "analyze_arg", [])), os.path.join(base, "analyze.log"),
                args.nice)
    row["analyze_s"] = round(t, 2)
    if rc != 0:
        row["error"] = "analyze failed (rc %d, %s)" % (rc, os.path.join(base, "analyze.log"))
        return row
    rep = json.load(open(os.path.join(adir, "report.json")))
    row["wall_s"] = round(rep.get("report", {}).get("total_wall_s", float("nan")), 3)
    ew = rep.get("edge_width") or {}  # the scan's blur as ct analyze measured it (null: not measured)
    if ew.get("psf_sigma_vox") is not None:
        row["psf_measured"] = ew["psf_sigma_vox"]
        row["psf_measured_sd"] = ew.get("edge_sigma_sd_vox") if ew.get("edge_sigma_sd_vox") is not None else ""
    floor_found = bool(rep.get("floor")) and rep["floor"].get("z_floor_vox") is not None
    row["floor_found"] = int(floor_found)
    row["tube_found"] = int(bool(rep.get("tube")) and rep["tube"].get("inner_radius_vox") is not None)
    score_path = os.path.join(base, "score.json")
    rc, t = run([args.ct, "score", os.path.join(sdir, "scene.json"), adir, "--json", score_path],
                os.path.join(base, "score.log"), args.nice)
    if rc != 0 or not os.path.exists(score_path):
        row["error"] = "score failed (rc %d, %s)" % (rc, os.path.join(base, "score.log"))
        return row
    s = json.load(open(score_path))
    row["recall"] = s["matched"] / s["true"] if s["true"] else float("nan")
    row["precision"] = s["matched"] / s["found"] if s["found"] else float("nan")
    row["false"], row["missed"] = s["false"], s["missed"]
    for key, col in (("centre_vox", "centre"), ("orientation_deg", "orient"), ("bend_deg", "bend"),
                     ("size_d_vox", "size")):
        if key in s:
            row[col + "_med"], row[col + "_p95"] = s[key]["median"], s[key]["p95"]
    if "contacts" in s:
        c = s["contacts"]
        row.update(contact_true=c["true"], contact_p=c["precision"], contact_r=c["recall"], contact_f1=c["f1"],
                   contact_f1_resolved=c["f1_resolved"], contact_false_far=c["false_far"],
                   contact_f1_target=c.get("f1_target", ""))
    if "floor_contacts" in s:
        c = s["floor_contacts"]
        row.update(floor_p=c["precision"], floor_r=c["recall"], floor_f1=c["f1"])
    try:
        row.update(breakdown(os.path.join(sdir, "scene.json"), adir, floor_found))
    except Exception as e:  # the breakdown is an extra; a failure is recorded, not fatal
        row["error"] = "breakdown: %s" % e
    try:  # the gaps' σ against their true errors, and the touching pairs against the poses' range
        g = gap_calibration.calibrate(os.path.join(sdir, "scene.json"), adir)
        json.dump(g, open(os.path.join(base, "gap_calibration.json"), "w"))
        row.update(gap_n=g["n"], gap_err_med=g.get("median_abs_error_vox", float("nan")),
                   gap_z_med=g.get("median_abs_z", float("nan")), gap_in_2sd=g.get("within_2sigma", float("nan")),
                   pairs_true=g["true_touching_pairs"], pairs_sure=g["sure_pairs"], pairs_possible=g["possible_pairs"],
                   pairs_called=g["called_pairs"], pairs_sure_false=g["sure_not_true"])
    except Exception as e:
        row["error"] = "gap calibration: %s" % e
    try:  # the fits' own σ (particles.csv) against their errors: a Gaussian's median |error| / σ is 1.54
        pc = gap_calibration.pose_calibration(os.path.join(sdir, "scene.json"), adir)
        json.dump(pc, open(os.path.join(base, "pose_calibration.json"), "w"))
        row.update(centre_z_med=pc.get("centre_z_med", ""), orient_z_med=pc.get("orientation_z_med", ""))
    except Exception as e:
        row["error"] = "pose calibration: %s" % e
    if args.clean:
        os.remove(os.path.join(sdir, "volume.raw"))
    return row


def write_outputs(rows, out):
    with open(os.path.join(out, "matrix.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(COLUMNS)
        for r in rows:
            w.writerow([fmt(r.get(c, "")) for c in COLUMNS])
    md_cols = [("name", "scene"), ("shape", "shape"), ("cnr", "CNR"), ("cnr_measured", "CNR meas"),
               ("container_fraction", "cf"), ("d_spread", "d ±"), ("psf", "psf"), ("psf_sigma", "σ"),
               ("psf_measured", "σ meas"),
               ("artefacts", "artefacts"), ("fbp_views", "FBP views"), ("fbp_dose", "dose"),
               ("recall", "recall"), ("precision", "prec"), ("centre_med", "ctr med"), ("centre_p95", "ctr p95"),
               ("orient_med", "ori med°"), ("orient_p95", "ori p95°"), ("bend_med", "bend med°"),
               ("bend_p95", "bend p95°"), ("size_med", "d err med"), ("contact_p", "cP"), ("contact_r", "cR"), ("contact_f1", "cF1"),
               ("contact_f1_resolved", "cF1 res"), ("contact_f1_target", "cF1 tgt"), ("pp_f1_own", "pp F1"), ("wall_r_own", "wall R"),
               ("wall_f1_own", "wall F1"), ("floor_found", "floor?"), ("floor_f1", "floor F1"),
               ("wall_s", "ct s"), ("render_s", "render s"), ("error", "error")]
    with open(os.path.join(out, "matrix.md"), "w") as f:
        f.write("| " + " | ".join(h for _, h in md_cols) + " |\n")
        f.write("|" + "---|" * len(md_cols) + "\n")
        for r in rows:
            f.write("| " + " | ".join(fmt(r.get(c, ""), 2 if c not in ("centre_med", "centre_p95") else 3)
                                      for c, _ in md_cols) + " |\n")
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("matplotlib missing: no matrix.png")
        return
    fig, axes = plt.subplots(2, 2, figsize=(11, 8))

    def num(r, k):
        try:
            return float(r[k])
        except (TypeError, ValueError, KeyError):
            return float("nan")

    for (yk, ylab), row_axes in zip((("recall", "particle recall"), ("contact_f1", "contact F1 (ct score, all)")),
                                    axes):
        for (xk, xlab), ax in zip((("cnr_x", "CNR (measured)"), ("container_fraction", "container fraction")),
                                  row_axes):
            for kind, mk in (("spheres", "o"), ("hexapods", "^")):
                sel = [r for r in rows if r["kind"] == kind]
                xs = [num(r, "cnr_measured") if xk == "cnr_x" else num(r, xk) for r in sel]
                ys = [num(r, yk) for r in sel]
                ax.scatter(xs, ys, marker=mk, label=kind, s=40)
                if yk == "contact_f1":
                    ws = [num(r, "wall_f1_own") for r in sel]
                    ax.scatter(xs, ws, marker=mk, facecolors="none", edgecolors="C3", s=60,
                               label=kind + ": wall F1 (own)")
                for x, y, r in zip(xs, ys, sel):
                    if not math.isnan(x) and not math.isnan(y):
                        ax.annotate(r["name"].split("-")[0], (x, y), fontsize=7, xytext=(3, 3),
                                    textcoords="offset points")
            if xk == "cnr_x" and any(num(r, "cnr_measured") > 0 for r in rows):
                ax.set_xscale("log")
            ax.set_xlabel(xlab)
            ax.set_ylabel(ylab)
            ax.set_ylim(-0.05, 1.05)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=7, loc="lower right")
    fig.suptitle("validation matrix (%s): independent renderer → ct analyze → ct score" % rows[0]["set"])
    try:
        fig.tight_layout()
        fig.savefig(os.path.join(out, "matrix.png"), dpi=90)
    except ValueError as e:  # nothing plottable yet (every scene failed)
        print("matrix.png not written: %s" % e)
    plt.close(fig)
    plot_errors(rows, out, plt, num)


def plot_errors(rows, out, plt, num):
    """matrix-errors.png: every accuracy figure and the run time (rows) against each imaging condition (columns):
    the measured CNR, the container's grey, the size spread, the PSF's σ over the σ the fit assumes (1 voxel) and
    the dose of the FBP scenes; one point per scene, by kind."""
    ys = [("recall", "particle recall", False), ("contact_f1", "contact F1", False),
          ("centre_med", "centre median (vox)", True), ("orient_med", "orientation median (°)", True),
          ("bend_p95", "bend p95 (°)", True), ("analyze_s", "ct analyze (s)", True)]
    xs = [("cnr_measured", "CNR (measured)", True), ("container_fraction", "container fraction", False),
          ("d_spread", "size spread (± fraction)", False), ("psf_ratio", "PSF σ / assumed σ", True),
          ("fbp_dose", "FBP dose (photons)", True)]
    fig, axes = plt.subplots(len(ys), len(xs), figsize=(3.2 * len(xs), 2.4 * len(ys)), squeeze=False)
    for i, (yk, ylab, ylog) in enumerate(ys):
        for j, (xk, xlab, xlog) in enumerate(xs):
            ax = axes[i][j]
            for kind, mk, colour in (("spheres", "o", "C0"), ("hexapods", "^", "C1")):
                pts = []
                for r in rows:
                    if r["kind"] != kind:
                        continue
                    x = num(r, "psf_sigma") / 1.0 if xk == "psf_ratio" else num(r, xk)
                    if xk == "fbp_dose" and not num(r, "fbp_views") > 0:
                        continue
                    y = num(r, yk)
                    if not (math.isnan(x) or math.isnan(y)) and (not ylog or y > 0) and (not xlog or x > 0):
                        pts.append((x, y))
                if pts:
                    ax.scatter(*zip(*pts), marker=mk, s=25, label=kind, color=colour)
            if xlog:
                ax.set_xscale("log")
            if ylog:
                ax.set_yscale("log")
            if i == len(ys) - 1:
                ax.set_xlabel(xlab, fontsize=8)
            if j == 0:
                ax.set_ylabel(ylab, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle("validation matrix (%s): errors and run time against the imaging conditions" % rows[0]["set"])
    try:
        fig.tight_layout()
        fig.savefig(os.path.join(out, "matrix-errors.png"), dpi=80)
    except ValueError as e:
        print("matrix-errors.png not written: %s" % e)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ct", required=True, help="the ct binary")
    ap.add_argument("--set", choices=["tuning", "heldout"], required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--quick", action="store_true", help="the 6-scene subset")
    ap.add_argument("--only", default="", help="comma-separated scene names (prefixes) to run")
    ap.add_argument("--nice", type=int, default=0, help="run the renderer and ct under nice -n N")
    ap.add_argument("--clean", action="store_true", help="delete each volume.raw once scored")
    ap.add_argument("--analyze-arg", action="append", default=[],
                    help="one more argument to every `ct analyze` (repeat it, e.g. --analyze-arg=--sphere-passes "
                         "--analyze-arg=1): a default measured against its alternatives")
    args = ap.parse_args(argv)
    args.ct = os.path.abspath(args.ct)
    if not os.access(args.ct, os.X_OK):
        print("not an executable: " + args.ct, file=sys.stderr)
        return 2
    scenes = tuning_set() if args.set == "tuning" else heldout_set()
    if args.quick:
        scenes = [s for s in scenes if s["quick"]]
    if args.only:
        keys = args.only.split(",")
        scenes = [s for s in scenes if any(s["name"].startswith(k) for k in keys)]
    os.makedirs(args.out, exist_ok=True)
    rows, failed = [], []
    t0 = time.time()
    for k, sc in enumerate(scenes):
        t = time.time()
        row = one_scene(sc, args.set, args)
        rows.append(row)
        if row["error"] and not row["error"].startswith(("breakdown", "gap calibration", "pose calibration")):
            failed.append((sc["name"], row["error"]))
        print("[%d/%d] %-40s %5.1f s  recall %s  contact F1 %s  %s" % (
            k + 1, len(scenes), sc["name"], time.time() - t, fmt(row["recall"]), fmt(row["contact_f1"]),
            row["error"]), flush=True)
        write_outputs(rows, args.out)
    # the gaps' σ pooled over the set, by kind (contacts.hpp surface_sd_vox was chosen on the tuning set's)
    results = []
    for sc in scenes:
        path = os.path.join(args.out, sc["name"], "gap_calibration.json")
        if os.path.exists(path):
            results.append((json.load(open(path)), sc["kind"]))
    pooled = gap_calibration.pooled_summary(results)
    json.dump(pooled, open(os.path.join(args.out, "gap_calibration.json"), "w"), indent=1)
    for kind, v in pooled.items():
        print("gap σ, %s: %d contacts, median |error/σ| %.2f (a Gaussian's 0.67), %.0f %% within 2σ" % (
            kind, v["n"], v["median_abs_z"], 100 * v["within_2sigma"]))
    pose = {}
    for sc in scenes:
        path = os.path.join(args.out, sc["name"], "pose_calibration.json")
        if os.path.exists(path):
            pc = json.load(open(path))
            pose.setdefault(sc["kind"], {"centre_z": [], "orientation_z": []})
            for k in ("centre_z", "orientation_z"):
                pose[sc["kind"]][k] += pc.get(k, [])
    pooled_pose = {kind: {k + "_med": float(np.median(v[k])) if v[k] else None for k in v} | {"n": len(v["centre_z"])}
                   for kind, v in pose.items()}
    json.dump(pooled_pose, open(os.path.join(args.out, "pose_calibration.json"), "w"), indent=1)
    for kind, v in pooled_pose.items():
        print("pose σ, %s: %d particles, median |error|/σ centre %s, orientation %s (a Gaussian's 1.54)" % (
            kind, v["n"], fmt(v["centre_z_med"]), fmt(v["orientation_z_med"])))
    print("%d scenes in %.0f s → %s" % (len(rows), time.time() - t0, os.path.join(args.out, "matrix.csv")))
    for name, err in failed:
        print("FAILED: %s: %s" % (name, err), file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
