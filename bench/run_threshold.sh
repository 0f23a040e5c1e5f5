#!/usr/bin/env bash
# Otsu benchmark, side by side with scikit-image on the same volume in the same run.
#   bench/run_threshold.sh [BUILD_DIR] [ROUNDS]     (default build, 3; run ./setup.sh build first)
# For 256³ and 512³, ROUNDS interleaved rounds, each a fresh process per side: skimage.filters.threshold_otsu
# (bench/peer_threshold.py: median of 5 calls; single-threaded), then bench_threshold (Google Benchmark, median of 3
# repetitions) with OMP_NUM_THREADS=1 — the like-for-like side — and with 2. Prints the medians over the rounds with
# min–max, the ratio skimage / libct at 1 thread against 1, and fails (exit 1) when the thresholds differ in any round.
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
rounds=${2:-3}
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
export OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}  # as ct itself runs
for n in 256 512; do
  ours_t=$("$build/bench/bench_threshold" --write-npy $n "$tmp/v$n.npy" | awk '{print $2}')
  for r in $(seq "$rounds"); do
    /usr/bin/python3 bench/peer_threshold.py "$tmp/v$n.npy" > "$tmp/peer_${n}_$r.txt"
    for th in 1 2; do
      OMP_NUM_THREADS=$th "$build/bench/bench_threshold" --benchmark_filter="/$n/" --benchmark_repetitions=3 \
        --benchmark_report_aggregates_only=true --benchmark_format=json > "$tmp/ct_${n}_${th}_$r.json"
    done
  done
  /usr/bin/python3 - "$tmp" $n "$ours_t" "$rounds" <<'PY'
import json, re, statistics, sys
tmp, n, ours_t, rounds = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
def med(name, th):
    out = []
    for r in range(1, rounds + 1):
        runs = {b["name"]: b for b in json.load(open(f"{tmp}/ct_{n}_{th}_{r}.json"))["benchmarks"]
                if b.get("aggregate_name") == "median"}
        out.append(runs[f"{name}/{n}/real_time_median"]["real_time"])
    return out
peer_t, peer_ms = set(), []
for r in range(1, rounds + 1):
    m = re.search(r"t = (\d+), median ([\d.]+) ms", open(f"{tmp}/peer_{n}_{r}.txt").read())
    peer_t.add(int(m.group(1)))
    peer_ms.append(float(m.group(2)))
cell = lambda v: f"{statistics.median(v):.1f} ({min(v):.1f}–{max(v):.1f}) ms"
g1, g2, s1, r1 = med("BM_OtsuGlobal", 1), med("BM_OtsuGlobal", 2), med("BM_OtsuPerSlice", 1), med("BM_ReadOnce", 1)
equal = peer_t == {ours_t}
print(f"{n}³, {rounds} rounds: skimage {cell(peer_ms)}; libct Otsu 1 thread {cell(g1)}, 2 threads {cell(g2)} "
      f"(per slice {statistics.median(s1):.1f} ms, one read {statistics.median(r1):.1f} ms at 1 thread) → "
      f"{statistics.median(peer_ms) / statistics.median(g1):.1f}× at 1 thread against 1; thresholds "
      f"{'equal' if equal else 'DIFFER'} ({ours_t} vs {sorted(peer_t)})")
sys.exit(0 if equal else 1)  # RESULTS.md states the thresholds are equal: fail when they are not
PY
done
