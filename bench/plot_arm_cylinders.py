#!/usr/bin/python3
"""Error against run time of the bend measurement, from the tables `bench_arm_cylinders` prints.

    build/bench/bench_arm_cylinders --n 8 > OUT.md
    bench/plot_arm_cylinders.py OUT.md OUT.png

One panel per case (α, d, straight or bent, noise): the median (filled) and p95 (open) |θ error| of every method row
against its time per particle, log-log; the grey-point line fits in black, the cylinder settings in colour.
"""
import re
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROW = re.compile(r"^\| (.+?) \| ([0-9.]+)° / ([0-9.]+)° / ([0-9.]+)° \| ([0-9.]+) \|$")


def parse(path):
    cases, cur = [], None
    for line in open(path, encoding="utf-8"):
        line = line.rstrip("\n")
        if line.startswith("### "):
            cur = {"title": line[4:], "rows": []}
            cases.append(cur)
            continue
        m = ROW.match(line)
        if m and cur is not None:
            cur["rows"].append((m.group(1), float(m.group(2)), float(m.group(3)), float(m.group(5))))
    return [c for c in cases if c["rows"]]


def main(src, out):
    cases = parse(src)
    if not cases:
        sys.exit(f"{src}: no bench_arm_cylinders tables found")
    cols = 3
    rows = (len(cases) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(5 * cols, 4 * rows), squeeze=False)
    labels = sorted({r[0] for c in cases for r in c["rows"]})
    colour = {name: ("black" if name.startswith("grey") else plt.cm.tab10(i % 10)) for i, name in enumerate(labels)}
    for ax, c in zip(axes.flat, cases):
        for name, med, p95, ms in c["rows"]:
            ax.loglog(ms, med, "o", color=colour[name], label=name)
            ax.loglog(ms, p95, "o", mfc="none", color=colour[name])
        ax.axhline(0.15, ls=":", color="grey")
        ax.axhline(0.4, ls="--", color="grey")
        ax.set_title(c["title"], fontsize=9)
        ax.set_xlabel("ms per particle")
        ax.set_ylabel("|θ error| (°): median ●, p95 ○")
    for ax in list(axes.flat)[len(cases):]:
        ax.axis("off")
    handles, names = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=2, fontsize=8)
    fig.suptitle("bend angles: error against run time (dotted / dashed: issue 4's median / p95 targets)")
    fig.tight_layout(rect=(0, 0.12, 1, 0.96))
    fig.savefig(out, dpi=90)


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    main(sys.argv[1], sys.argv[2])
