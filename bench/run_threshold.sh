#!/usr/bin/env bash
# Otsu benchmark, side by side with scikit-image on the same volume in the same run.
#   bench/run_threshold.sh [BUILD_DIR]     (default build; run ./setup.sh build first)
# Prints, for 256³ and 512³: libct's median time for global Otsu, per-slice Otsu and one plain read of the data,
# skimage.filters.threshold_otsu's median time, the speed ratio, and checks that both thresholds are equal (exit 1
# when they differ).
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2} OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}  # as ct itself runs
"$build/bench/bench_threshold" --benchmark_repetitions=5 --benchmark_report_aggregates_only=true \
  --benchmark_format=json > "$tmp/ct.json"
for n in 256 512; do
  ours_t=$("$build/bench/bench_threshold" --write-npy $n "$tmp/v$n.npy" | awk '{print $2}')
  peer=$(/usr/bin/python3 bench/peer_threshold.py "$tmp/v$n.npy")
  /usr/bin/python3 - "$tmp/ct.json" $n "$ours_t" "$peer" <<'PY'
import json, re, sys
runs = {b["name"]: b for b in json.load(open(sys.argv[1]))["benchmarks"] if b.get("aggregate_name") == "median"}
n, ours_t, peer = sys.argv[2], int(sys.argv[3]), sys.argv[4]
m = re.search(r"t = (\d+), median ([\d.]+) ms", peer)
peer_t, peer_ms = int(m.group(1)), float(m.group(2))
g = runs[f"BM_OtsuGlobal/{n}/real_time_median"]["real_time"]
s = runs[f"BM_OtsuPerSlice/{n}/real_time_median"]["real_time"]
r = runs[f"BM_ReadOnce/{n}/real_time_median"]["real_time"]
print(f"{n}³: libct Otsu {g:.1f} ms (per slice {s:.1f} ms, one read {r:.1f} ms), skimage {peer_ms:.1f} ms "
      f"→ {peer_ms / g:.1f}× faster; thresholds {'equal' if peer_t == ours_t else 'DIFFER'} ({ours_t} vs {peer_t})")
sys.exit(0 if peer_t == ours_t else 1)  # RESULTS.md states the thresholds are equal: fail when they are not
PY
done
