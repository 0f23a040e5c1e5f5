#!/usr/bin/env python3
"""DEM error against run time (bench/results/dem.md): reads the JSON lines printed by bench_dem and writes
bench/dem_error_vs_time.png.

Usage: python3 bench/plot_dem.py SWEEP.jsonl POURS.jsonl [-o bench/dem_error_vs_time.png]
  (any file works whose JSON lines start with "{": bench/results/dem.md carries the measured lines, so
   `python3 bench/plot_dem.py bench/results/dem.md bench/results/dem.md` redraws the committed plot)
  SWEEP.jsonl: `bench_dem sweep` (head-on collision: restitution and Hertz overlap errors, rows collision_dt and
               collision_softening);
  POURS.jsonl: the α = 10, 100-particle pours,
               `bench_dem pour 30 100 5 <softening> 1 10 1 0 <steps_per_collision> [<rayleigh_fraction>]`:
               packing fraction against CPU time. The pour has no exact answer: the dotted reference is the run at
               the real modulus (softening 1) and the default step; the scatter of the runs that differ only in
               the step is the run-to-run variation of one pour.
"""
import argparse
import json

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def read(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip().startswith("{")]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("sweep")
    ap.add_argument("pours")
    ap.add_argument("-o", default="bench/dem_error_vs_time.png")
    a = ap.parse_args()
    sweep = read(a.sweep)
    pours = [r for r in read(a.pours) if r["bench"] == "pour" and r["n"] == 100 and abs(r["alpha"] - 10) < 0.01]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.8))

    dt_rows = [r for r in sweep if r["bench"] == "collision_dt"]
    t = [r.get("wall_s", r["cpu_s"]) * 1e6 for r in dt_rows]
    ax1.loglog(t, [abs(r["e_rel_err"]) for r in dt_rows], "o-", label="|e error| (set 0.6)")
    ax1.loglog(t, [abs(r["undamped_overlap_rel_err"]) for r in dt_rows], "s-", label="|δ_max error| (undamped)")
    for r, x in zip(dt_rows, t):
        ax1.annotate(f"dt = t_c/{r['steps_per_collision']:.0f}", (x, abs(r["e_rel_err"])), fontsize=7,
                     xytext=(4, 4), textcoords="offset points")
    soft = [r for r in sweep if r["bench"] == "collision_softening"]
    ax1.loglog([r.get("wall_s", r["cpu_s"]) * 1e6 for r in soft], [abs(r["e_rel_err"]) for r in soft], "^", color="C2",
               label="|e error|, softened E (dt = t_c/50)")
    ax1.axhline(0.01, color="grey", ls=":", lw=1)
    ax1.text(ax1.get_xlim()[0], 0.0105, " 1 % (test tolerance)", fontsize=7, color="grey")
    ax1.set_xlabel("wall time per collision (µs, median of 5 batches of 40)")
    ax1.set_ylabel("relative error")
    ax1.set_title("Two 9.5 mm acrylic spheres head-on, 1 m/s")
    ax1.legend(fontsize=8)

    ref = [p for p in pours if p["softening"] == 1 and p["steps_per_collision"] == 50]
    for key, mk, lab in (("phi_bulk", "o", "bulk (mid-bed)"), ("phi_to_top", "s", "to the highest point")):
        xs = [p["cpu_s"] for p in pours]
        ys = [p[key] for p in pours]
        ax2.semilogx(xs, ys, mk, label=lab + ", CPU time")
        ax2.semilogx([p["wall_s"] for p in pours], ys, mk, mfc="none", color="grey",
                     label=lab + ", wall time (shared machine)")
        for p in pours:
            ax2.annotate(f"s={p['softening']:g}, dt={p['dt_s'] * 1e6:.1f} µs", (p["cpu_s"], p[key]), fontsize=6,
                         xytext=(4, -8 if key == "phi_to_top" else 4), textcoords="offset points")
        if ref:
            ax2.axhline(ref[0][key], color="grey", ls=":", lw=1)
    ax2.set_xlabel("time of the pour (s, 1 thread): filled CPU, hollow wall")
    ax2.set_ylabel("packing fraction")
    ax2.set_title("Pour α = 10, 100 particles (dotted: real modulus, dt = t_c/50)")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(a.o, dpi=120)
    print("wrote", a.o)


if __name__ == "__main__":
    main()
