#!/usr/bin/env bash
# Installs the built libct into a temporary prefix, then configures, builds and runs, against it, tests/consumer
# (one stage) and examples/analyze_file (the whole pipeline on a committed synthetic scan: all 30 particles found).
#   run.sh BUILD_DIR CONSUMER_SRC EXAMPLE_SRC VOLUME
set -euo pipefail
build_dir=$1; src_dir=$2; example_dir=$3; volume=$4
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
cmake --install "$build_dir" --prefix "$tmp/prefix" >/dev/null
export LD_LIBRARY_PATH="$tmp/prefix/lib:${LD_LIBRARY_PATH:-}"
for p in "$src_dir:consumer" "$example_dir:analyze_file"; do
  cmake -S "${p%%:*}" -B "$tmp/${p##*:}" -G Ninja -DCMAKE_PREFIX_PATH="$tmp/prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$tmp/${p##*:}" >/dev/null
done
out=$("$tmp/consumer/consumer")
echo "$out"
grep -qx "consumer: otsu threshold 1000" <<<"$out" || { echo "consumer: wrong threshold" >&2; exit 1; }
out=$("$tmp/analyze_file/analyze_file" "$volume" 3.0 9.9)
echo "$out"
grep -qx "30 particles" <<<"$out" || { echo "analyze_file: expected 30 particles" >&2; exit 1; }
grep -q "^rigid cluster (top 14 % by theta): 4 particles" <<<"$out" || { echo "analyze_file: no rigid cluster of 4" >&2; exit 1; }
if "$tmp/analyze_file/analyze_file" "$volume.missing" 3.0 9.9 2>"$tmp/err"; then
  echo "analyze_file: a missing file was accepted" >&2; exit 1
fi
grep -q "volume.raw.missing" "$tmp/err" || { echo "analyze_file: the error does not name the file" >&2; exit 1; }
echo "consumer and example: ok"
