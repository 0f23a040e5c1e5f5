#!/usr/bin/env python3
"""ctest: two scenes of the INDEPENDENT renderer (tests/peers/independent_render.py) with a tube and floor less dense
than the particles — polydisperse spheres (d ± 25 %, container at 0.4 of the contrast) and α = 3.3 hexapods
(container at 0.4, correlated noise, a two-Gaussian PSF) — through `ct analyze` and `ct score` (bench/validation's
tuning scenes t2 and t5): every particle found but the spheres' (≥ 97.5 %, after the polydisperse re-run), the wall's and the floor's contacts found
(recall ≥ 0.9; the spheres' floor ≥ 0.85), contact F1 over all pairs ≥ 0.9, no false contact at a gap ≥ 1 voxel; the
contact gaps' σ and the fits' own σ against their true errors (bench/validation/gap_calibration.py).

    check_containers.py CT_BINARY WORK_DIR
"""
import json
import os
import shutil
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "bench", "validation"))
import run_matrix  # noqa: E402  (re-executes itself under /usr/bin/python3 when numpy is missing)


def main():
    ct, work = sys.argv[1], sys.argv[2]
    shutil.rmtree(work, ignore_errors=True)
    os.makedirs(work)

    class Args:
        pass

    args = Args()
    args.ct, args.out, args.nice, args.clean = ct, work, 0, True
    scenes = {s["name"]: s for s in run_matrix.tuning_set()}
    bad = []
    # the spheres: two of the smallest (d − 25 %) are lost by the erosion of d/3 and their floor contacts with them
    # (at the polydisperse spheres' second erosion of d/4 one is still lost; without it two were)
    for name, min_recall, min_floor in (("t2-sph-poly-cf0.4", 0.975, 0.85), ("t5-hex-cf0.4-corr-2g0.5", 1.0, 0.9)):
        row = run_matrix.one_scene(scenes[name], "tuning", args)
        if row["error"]:
            bad.append("%s: %s" % (name, row["error"]))
            continue
        def num(k):  # an empty cell (no floor found, nothing scored) counts as 0
            try:
                return float(row[k])
            except (TypeError, ValueError):
                return 0.0
        checks = [("recall", num("recall"), min_recall), ("wall recall", num("wall_r_own"), 0.9),
                  ("floor recall", num("floor_r_own"), min_floor), ("contact F1", num("contact_f1"), 0.9)]
        for what, got, need in checks:
            print("%-26s %-13s %.3f (need ≥ %.2f)" % (name, what, got, need))
            if not got >= need:
                bad.append("%s: %s %.3f < %.2f" % (name, what, got, need))
        stages = [st["stage"] for st in json.load(open(os.path.join(work, name, "analysis", "report.json")))
                  ["report"]["stages"]]
        if ("polydisperse spheres" in stages) != name.startswith("t2"):
            bad.append("%s: the polydisperse re-run %s" % (name, "did not run" if name.startswith("t2") else "ran"))
        if int(num("contact_false_far")) != 0:
            bad.append("%s: %s contacts called at a gap ≥ 1 voxel" % (name, row["contact_false_far"]))
        # the gaps' σ (contacts.hpp gap_sd_vox): no pair the poses call surely touching is apart; the |error / σ|
        # has a median at most a factor 2 above a Gaussian's 0.674 (σ not too small: the spheres since their refit
        # with the neighbours modelled: 0.78 here, 1.3 before) and at most a factor 3 below it, as the poses' own σ
        # below (t5's correlated noise overstates its poses' σ ~2× and the gaps inherit them: 0.33 since the tube's
        # radii come from its wall profile; the radii's bias into the faint wall had lifted it to 0.51); and, for
        # the hexapods, the true touching pairs lie in the range the poses allow
        hexapods = name.startswith("t5")
        sure_false, z = int(num("pairs_sure_false")), num("gap_z_med")
        print("%-26s %-13s %.3f (need %.3f–%.2f); surely touching but apart: %d" % (name, "gap |z| med", z, 0.225,
                                                                                    1.35, sure_false))
        if sure_false or not 0.225 <= z <= 1.35:
            bad.append("%s: gap calibration: median |z| %.3f, %d sure pairs apart" % (name, z, sure_false))
        # the fits' own σ (particles.csv centre_sd_vox, orientation_sd_deg) against their errors: the median of
        # |error| / σ within a factor 3 of a Gaussian's 1.54 (t2 2.5, t5 0.91 and 0.69: its correlated noise's
        # factor overstates σ)
        for col in ("centre_z_med",) + (("orient_z_med",) if hexapods else ()):
            zc = num(col)
            print("%-26s %-13s %.3f (need 0.51–4.6)" % (name, col, zc))
            if not 0.51 <= zc <= 4.6:
                bad.append("%s: pose calibration: %s %.3f outside 0.51–4.6" % (name, col, zc))
        if name.startswith("t5") and not num("pairs_sure") <= num("pairs_true") <= num("pairs_possible"):
            bad.append("%s: true touching pairs %d outside the poses' range %d–%d" % (
                name, num("pairs_true"), num("pairs_sure"), num("pairs_possible")))
    for b in bad:
        print("FAILED", b)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
