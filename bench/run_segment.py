#!/usr/bin/python3
"""The end-to-end row a user compares against first: `ct segment` (read → Otsu → exact-EDT erosion → label, streamed)
against the same chain scripted with scikit-image and scipy (bench/peer_segment.py), on one file, in one run.

  bench/run_segment.py [--ct build/apps/ct] [--size 320] [--reps 3] [--work /tmp/ct-segment]

The scene: `ct synth --random` hexapods (d = 10 voxels, α = 3.3, blur σ 1, noise 10 %), 150 per 320³ (a particle
fraction of ≈ 3 %: fewer and Otsu splits the background's own noise), in a SIZE³ 16-bit raw file, made once in
WORK. Then REPS rounds, each running, in this order, the peer (single-threaded: numpy, scipy and
skimage do not thread here), `ct segment` with OMP_NUM_THREADS=1 and `ct segment` with 2 threads, every one a fresh
process under /usr/bin/time (wall, user + system CPU, peak RSS). ct runs with --tube none --floor none
--denoise-below-cnr 0 and the peer's erosion radius and speck size, so both do the same work (ct also measures the
noise, a few ms). Prints the medians with min–max and the ratios peer / ct at 1 thread (the like-for-like one) and
at ct's 2; exits 1 when any round's threshold, foreground, core or component count differs between the two.
The file is read from the page cache in every run (the first round warms it; its times count too).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
R_VOX = 10.0 / 3.0  # d/3 at d = 10 voxels
MIN_VOXELS = 10


def timed(cmd, env=None):
    """(stdout, wall s, cpu s, peak RSS bytes) of one process under /usr/bin/time; raises on failure."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as tf:
        p = subprocess.run(["/usr/bin/time", "-o", tf.name, "-f", "%e %U %S %M"] + cmd, capture_output=True,
                           text=True, env=env)
        if p.returncode != 0:
            raise RuntimeError("%s failed (rc %d): %s" % (" ".join(cmd), p.returncode, p.stderr[-2000:]))
        wall, user, sys_, rss_kib = tf.read().split()[-4:]
    return p.stdout, float(wall), float(user) + float(sys_), int(rss_kib) * 1024


def summary(v):
    return "%.3f (%.3f–%.3f)" % (statistics.median(v), min(v), max(v))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ct", default=os.path.join(ROOT, "build", "apps", "ct"))
    ap.add_argument("--size", type=int, default=320)
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--work", default="/tmp/ct-segment")
    a = ap.parse_args()
    if a.reps < 1 or a.size < 96:
        print("run_segment: --reps must be ≥ 1 and --size ≥ 96", file=sys.stderr)
        return 2
    scene = os.path.join(a.work, "scene%d" % a.size)
    vol = os.path.join(scene, "volume.raw")
    if not os.path.exists(vol):
        count = round(150 * (a.size / 320) ** 3)
        subprocess.run([a.ct, "synth", "--random", str(count), "--size", str(a.size), "--voxel-mm", "0.1", "--d-mm", "1",
                        "--L-mm", "3.3", "--blur-vox", "1", "--noise", "0.1", "--seed", "5", "--out", scene],
                       check=True, capture_output=True)
    n = str(a.size)
    peer_cmd = ["/usr/bin/python3", os.path.join(HERE, "peer_segment.py"), vol, n, n, n, "%.10g" % R_VOX,
                str(MIN_VOXELS)]
    res = {"peer": [], "ct1": [], "ct2": []}
    mismatches = []
    for rep in range(a.reps):
        out, w, c, m = timed(peer_cmd)
        peer = json.loads(out)
        res["peer"].append((w, c, m))
        for threads in (1, 2):
            out_dir = os.path.join(a.work, "out%d" % threads)
            env = dict(os.environ, OMP_NUM_THREADS=str(threads), OMP_WAIT_POLICY="PASSIVE")
            _, w, c, m = timed([a.ct, "segment", vol, "--out", out_dir, "--d-mm", "1", "--L-mm", "3.3", "--tube",
                                "none", "--floor", "none", "--erosion-vox", "%.10g" % R_VOX, "--min-voxels",
                                str(MIN_VOXELS), "--denoise-below-cnr", "0"], env)
            res["ct%d" % threads].append((w, c, m))
            seg = json.load(open(os.path.join(out_dir, "report.json")))["segmentation"]
            for key in ("threshold", "foreground_voxels", "core_voxels", "components"):
                if seg[key] != peer[key]:
                    mismatches.append("round %d, %d thread(s): %s ct %s, peer %s" % (rep + 1, threads, key, seg[key],
                                                                                     peer[key]))
        print("round %d: threshold %d, %d foreground, %d core voxels, %d components (peer)" % (
            rep + 1, peer["threshold"], peer["foreground_voxels"], peer["core_voxels"], peer["components"]),
            flush=True)
    print("\n%d³ uint16 (%.0f MB), %d rounds; wall s, CPU s, peak RSS MiB: median (min–max)" % (
        a.size, a.size ** 3 * 2 / 1e6, a.reps))
    label = {"peer": "skimage + scipy (1 thread)", "ct1": "ct segment, 1 thread", "ct2": "ct segment, 2 threads"}
    for k in ("peer", "ct1", "ct2"):
        w, c, m = zip(*res[k])
        print("%-28s wall %s  CPU %s  RSS %s" % (label[k], summary(w), summary(c), summary([x / 2 ** 20 for x in m])))
    med = {k: statistics.median(x[0] for x in v) for k, v in res.items()}
    rss = {k: statistics.median(x[2] for x in v) for k, v in res.items()}
    print("peer / ct wall: %.1f× at 1 thread against 1, %.1f× against ct's 2; peak RSS peer / ct(1) %.1f×" % (
        med["peer"] / med["ct1"], med["peer"] / med["ct2"], rss["peer"] / rss["ct1"]))
    for x in mismatches:
        print("DIFFER:", x, file=sys.stderr)
    print("results %s" % ("DIFFER" if mismatches else "equal (threshold, foreground, core, components)"))
    return 1 if mismatches else 0


if __name__ == "__main__":
    sys.exit(main())
