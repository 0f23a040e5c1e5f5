#!/usr/bin/env bash
# The paper-scale `ct analyze` against the machine's limits, stage by stage (bench/RESULTS.md, "Against the physical
# limit"): on the 1500³ scan of bench/run_chain.sh (made there when missing),
#   1. the sequential read bandwidth of that file: `dd bs=64M` with the page cache dropped (cold) and again (warm);
#   2. the memory bandwidth (bench_memory, STREAM-like, 1 and 2 threads) and the erosion kernel in cache
#      (bench_distance, BM_Erode/64: a mask that stays in L2, 1 thread);
#   3. ROUNDS rounds (default 2) of `ct analyze` streamed, page cache cold then warm, each report.json keeping every
#      stage's wall time, CPU time and bytes read;
# then bench/limits_table.py prints the per-stage table from those files.
#   bench/run_limits.sh [BUILD_DIR] [WORK_DIR] [ROUNDS]
# Dropping the page cache needs root; without it the cold runs are skipped and the script says so. The runs are
# sequential on purpose: nothing else of ours should run meanwhile (the machine is shared: quote medians).
set -euo pipefail
cd "$(dirname "$0")/.."
build=${1:-build}; work=${2:-/tmp/ct-chain}; rounds=${3:-2}
scan="$work/scan1500.raw"
[ -f "$scan" ] || bench/run_chain.sh 1500 "$build" "$work"
out="$work/limits"
mkdir -p "$out"
export OMP_NUM_THREADS=2 OMP_WAIT_POLICY=PASSIVE
can_drop=0
if [ -w /proc/sys/vm/drop_caches ]; then can_drop=1; else echo "not root: the page cache cannot be dropped, cold runs skipped"; fi
drop() { sync; echo 3 > /proc/sys/vm/drop_caches; }

: > "$out/dd.txt"
for r in $(seq 1 "$rounds"); do
  if [ $can_drop = 1 ]; then
    drop
    echo "cold $(dd if="$scan" of=/dev/null bs=64M 2>&1 | tail -1)" >> "$out/dd.txt"
  fi
  echo "warm $(dd if="$scan" of=/dev/null bs=64M 2>&1 | tail -1)" >> "$out/dd.txt"
done
cat "$out/dd.txt"
"$build/bench/bench_memory" --gib 2 --rounds 5 | tee "$out/memory.txt"
OMP_NUM_THREADS=1 "$build/bench/bench_distance" --benchmark_filter='BM_Erode/64/' --benchmark_repetitions=5 \
  --benchmark_format=json > "$out/erode_in_cache.json"

for r in $(seq 1 "$rounds"); do
  for cache in cold warm; do
    [ $cache = cold ] && { [ $can_drop = 1 ] || continue; drop; }
    d="$out/analyze_${cache}_$r"
    rm -rf "$d"
    /usr/bin/time -f "$cache $r: %e s wall, %U user, %S sys, %M KiB peak" \
      "$build/apps/ct" analyze "$scan" --out "$d" --d-mm 3 --L-mm 30 > "$d.log" 2>&1
    tail -1 "$d.log"
  done
done
python3 bench/limits_table.py "$out"
