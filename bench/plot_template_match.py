#!/usr/bin/python3
"""Error against run time of the pose stage, from bench_template_match --csv FILE.

    bench/plot_template_match.py FILE.csv OUT.png

Left: median and p95 orientation error against CPU time per particle (initial pose + matching) for every
setting row (one marker per row, scene by colour). Right: median orientation and centre errors against the image's
noise and blur (α = 3.3, d = 10 voxels).
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main(src, out):
    lines = list(csv.reader(open(src, encoding="utf-8")))
    head, rows = lines[0], []
    for f in lines[1:]:
        # unquoted files: the scene names hold one comma ("α 3.3, d 10"), the settings may hold more
        if len(f) > len(head):
            extra = len(f) - len(head)
            f = [",".join(f[:2]), ",".join(f[2:3 + extra - 1])] + f[3 + extra - 1:]
        if len(f) != len(head):
            continue  # a truncated last line (the benchmark still running)
        r = dict(zip(head, f))
        for k in head[2:]:
            r[k] = float(r[k])
        rows.append(r)
    fig, (a, b) = plt.subplots(1, 2, figsize=(13, 5))
    colours = {}
    for r in rows:
        if r["n"] == 0 or r["setting"].startswith(("noise", "blur")):
            continue
        c = colours.setdefault(r["scene"], f"C{len(colours)}")
        t = r["init_ms"] + r["match_ms"]
        a.scatter(t, r["orient_med"], color=c, marker="o")
        a.scatter(t, r["orient_p95"], color=c, marker="^", alpha=0.5)
        a.annotate(r["setting"], (t, r["orient_med"]), fontsize=6, alpha=0.7)
    for s, c in colours.items():
        a.scatter([], [], color=c, label=s)
    a.scatter([], [], color="k", marker="o", label="median")
    a.scatter([], [], color="k", marker="^", alpha=0.5, label="95th percentile")
    a.axhline(0.1, color="grey", ls="--", lw=0.8)
    a.axhline(0.3, color="grey", ls=":", lw=0.8)
    a.set_xscale("log")
    a.set_yscale("log")
    a.set_xlabel("CPU time per particle (ms): initial pose + template matching")
    a.set_ylabel("orientation error (°)")
    a.set_title("settings (targets: median 0.1°, p95 0.3°)")
    a.legend(fontsize=7)
    for key, marker in (("noise", "o"), ("blur", "s")):
        sel = [r for r in rows if r["setting"].startswith(key) and r["n"] > 0 and "psf 1.0" not in r["setting"]]
        if key == "noise":
            xs = [0.0] + [float(r["setting"].split()[1]) / 100 for r in sel]
            base = [r for r in rows if r["scene"].startswith("α 3.3") and r["setting"] == "default"]
            sel = base + sel
        else:
            xs = [1.0] + [float(r["setting"].split()[1].rstrip(",")) for r in sel]
            base = [r for r in rows if r["scene"].startswith("α 3.3") and r["setting"] == "default"]
            sel = base + sel
        if key == "noise":
            xs[0] = 0.10
        pts = sorted(zip(xs, sel), key=lambda p: p[0])
        b.plot([p[0] for p in pts], [p[1]["orient_med"] for p in pts], marker=marker,
               label=f"orientation median (°) vs {key} ({'σ_n / contrast' if key == 'noise' else 'σ voxels'})")
        b.plot([p[0] for p in pts], [p[1]["centre_med"] for p in pts], marker=marker, ls="--",
               label=f"centre median (voxels) vs {key}")
    b.set_xlabel("noise σ / contrast, or blur σ (voxels)")
    b.set_ylabel("error")
    b.set_title("α = 3.3, d = 10 voxels: noise and blur")
    b.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
