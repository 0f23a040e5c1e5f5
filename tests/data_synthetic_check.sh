#!/usr/bin/env bash
# data-synthetic/ is exactly what data-synthetic/regenerate.sh makes: regenerate into a temporary folder, compare.
set -euo pipefail
build=$1; src=$2
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
"$src/data-synthetic/regenerate.sh" "$build" "$tmp" > /dev/null
status=0
for d in "$tmp"/*/; do
  name=$(basename "$d")
  diff -r "$d" "$src/data-synthetic/$name" > /dev/null || { echo "data-synthetic/$name differs from its regeneration"; status=1; }
done
[ $status -eq 0 ] && echo "data-synthetic: $(ls "$tmp" | wc -l) scenes regenerated identically"
exit $status
