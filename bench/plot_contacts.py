#!/usr/bin/env python3
"""Plots of bench_contacts --pairs-csv FILE: the merge level of rendered rod pairs against the surface gap (per blur,
with the median and contrast thresholds), the fraction called in contact per rule, and F1 against the time per
candidate for the box sizes (error against run time).

    build/bench/bench_contacts --pairs-csv /tmp/contacts_pairs.csv
    python3 bench/plot_contacts.py /tmp/contacts_pairs.csv bench/results/contacts.png
"""
import csv
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(open(sys.argv[1]))]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.5))
    # 1: merge level / contrast against the gap
    colours = {0.5: "tab:blue", 1.0: "tab:orange", 1.5: "tab:red"}
    for blur, c in colours.items():
        sel = [r for r in rows if r["box_d"] == -0.6 and r["blur"] == blur]
        ax[0].scatter([r["gap"] + 0.04 * (blur - 1) for r in sel], [r["local_fraction"] for r in sel], s=8, c=c,
                      alpha=0.6, label=f"blur σ = {blur}")
    ax[0].axhline(0.5, ls=":", c="k", label="median (Otsu ≈ 0.5)")
    ax[0].axhline(0.75, ls="--", c="k", label="contrast threshold 0.75")
    ax[0].set_xlabel("surface gap (voxels)")
    ax[0].set_ylabel("merge level (fraction of the contrast)")
    ax[0].set_title("local box test (smoothed), d = 10 voxels, noise 0–10 %")
    ax[0].legend(fontsize=8)
    # 2: fraction called in contact per rule
    gaps = sorted({r["gap"] for r in rows})
    rules = [("local", -0.6, 0.75, "local box smoothed, contrast 0.75", "-"),
             ("local", 0.6, 0.75, "local box raw, contrast 0.75", "--"),
             ("local", -0.6, 0.5, "local box smoothed, median", ":"),
             ("global", 0.6, 0.75, "global, contrast 0.75", "-."), ("global", 0.6, 0.5, "global, median", ":")]
    for key, box, t, name, ls in rules:
        f = []
        for g in gaps:
            sel = [r for r in rows if r["box_d"] == box and r["gap"] == g]
            f.append(sum(r[key + "_fraction"] > t for r in sel) / max(1, len(sel)))
        ax[1].plot(gaps, f, ls, marker="o", label=name)
    ax[1].axvline(0.0, c="grey", lw=0.5)
    ax[1].set_xlabel("surface gap (voxels)")
    ax[1].set_ylabel("fraction called in contact")
    ax[1].set_title("truth: contact iff gap ≤ 0")
    ax[1].legend(fontsize=8)
    # 3: F1 (gaps 0, 1, 2, 3) against time per candidate, per box size (blur 1, noise 10 %)
    for box in sorted({r["box_d"] for r in rows}):
        sel = [r for r in rows if r["box_d"] == box and r["blur"] == 1.0 and r["noise"] == 0.1
               and (r["gap"] == 0 or r["gap"] >= 1)]
        if not sel:
            continue
        tp = sum(r["gap"] <= 0 and r["local_fraction"] > 0.75 for r in sel)
        fp = sum(r["gap"] > 0 and r["local_fraction"] > 0.75 for r in sel)
        fn = sum(r["gap"] <= 0 and r["local_fraction"] <= 0.75 for r in sel)
        f1 = 2 * tp / max(1, 2 * tp + fp + fn)
        t = sorted(r["t_local_s"] for r in sel)[len(sel) // 2]
        ax[2].scatter([1e6 * t], [f1], s=40)
        ax[2].annotate(f"box {abs(box)} d" + (" smoothed" if box < 0 else " raw"), (1e6 * t, f1), textcoords="offset points", xytext=(5, 5), fontsize=8)
    sel = [r for r in rows if r["box_d"] == 0.6 and r["blur"] == 1.0 and r["noise"] == 0.1
           and (r["gap"] == 0 or r["gap"] >= 1)]
    if sel:
        tp = sum(r["gap"] <= 0 and r["global_fraction"] > 0.75 for r in sel)
        fp = sum(r["gap"] > 0 and r["global_fraction"] > 0.75 for r in sel)
        fn = sum(r["gap"] <= 0 and r["global_fraction"] <= 0.75 for r in sel)
        t = sorted(r["t_global_s"] for r in sel)[len(sel) // 2]
        ax[2].scatter([1e6 * t], [2 * tp / max(1, 2 * tp + fp + fn)], marker="x", s=60, c="k")
        ax[2].annotate("global mode", (1e6 * t, 2 * tp / max(1, 2 * tp + fp + fn)), textcoords="offset points",
                       xytext=(5, -12), fontsize=8)
    ax[2].set_xscale("log")
    ax[2].set_xlabel("time per candidate (µs, one thread)")
    ax[2].set_ylabel("F1 (gaps 0, 1, 2, 3 voxels)")
    ax[2].set_title("error against run time (blur 1, noise 10 %)")
    fig.tight_layout()
    fig.savefig(sys.argv[2], dpi=110)


if __name__ == "__main__":
    main()
