#!/usr/bin/env bash
# Paper-scale chain: read → Otsu → binarize → erode (r = d/3) → label on an N³ 16-bit scan (default N = 1500:
# 3.4×10⁹ voxels, 6.75 GB on disk), with wall time and peak RSS from /usr/bin/time.
#   bench/run_chain.sh [N] [BUILD_DIR] [WORK_DIR]
# The scan is made once in WORK_DIR (default /tmp/ct-chain) and kept for re-runs.
set -euo pipefail
cd "$(dirname "$0")/.."
n=${1:-1500}; build=${2:-build}; work=${3:-/tmp/ct-chain}
mkdir -p "$work"
scan="$work/scan$n.raw"
if [ ! -f "$scan" ] || [ ! -f "$scan.json" ]; then
  echo "making $scan ..."
  /usr/bin/time -f "make: %e s wall, %M KiB peak RSS" "$build/bench/bench_chain" make "$n" "$scan"
fi
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2} OMP_WAIT_POLICY=${OMP_WAIT_POLICY:-PASSIVE}  # as ct itself runs
/usr/bin/time -f "chain: %e s wall, %M KiB peak RSS" \
  "$build/apps/ct" segment "$scan" --out "$work/out$n" --d-mm 3 --L-mm 30 2>&1 | tee "$work/chain$n.log"
