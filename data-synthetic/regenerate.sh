#!/usr/bin/env bash
# Regenerates every scene of data-synthetic/ bit for bit (volumes, scenes, ground truth).
#   data-synthetic/regenerate.sh [BUILD_DIR] [OUT_DIR]      (defaults: build, data-synthetic itself)
# Scenes (each folder: scene.json, volume.raw + volume.raw.json (16-bit), truth.json, particles.csv, contacts.csv,
# near_pairs.csv; every volume blurred with σ = 1 voxel and Gaussian noise σ = 10 % of the particle contrast):
#   single/       one straight hexapod, α = 3.3, d = 10 voxels
#   bent/         three α = 6.7 hexapods with arms bent by 2°, 4°, 8° at the tip (true bend angles in the truth)
#   pairs/        five crossing pairs with surface gaps 0, 0.5, 1, 2, 3 voxels (contacts and near pairs)
#   pour-a3.3/    30 hexapods α = 3.3 poured by the DEM into a 30 mm tube (tube rendered), 0.3 mm voxels
#   pour-a10/     15 hexapods α = 10 poured into a 60 mm tube, 0.5 mm voxels
#   spheres/      24 acrylic spheres of 9.5 mm poured into a 40 mm tube, 0.5 mm voxels
# The DEM pours use a softened modulus (E × 0.01, recorded in each scene's meta) to stay quick; the time step
# and the settling test are the automatic ones. Run reports (timings) are not kept: they differ run to run.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
build=${1:-$here/../build}
out=${2:-$here}
ct="$build/apps/ct"
render="--blur-vox 1 --noise 0.1 --seed 1"
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
/usr/bin/python3 "$here/make_scenes.py" "$tmp"
for s in single bent pairs; do
  "$ct" synth "$tmp/$s.json" --out "$out/$s" $render > /dev/null
done
"$ct" dem --out "$tmp/p33" --L-mm 9.9 --count 30 --per-release 5 --tube-diameter-mm 30 --voxel-mm 0.3 \
  --softening 0.01 --max-time-s 4 --seed 3 > /dev/null
"$ct" synth "$tmp/p33/scene.json" --out "$out/pour-a3.3" $render > /dev/null
"$ct" dem --out "$tmp/p10" --L-mm 30 --count 15 --per-release 5 --tube-diameter-mm 60 --voxel-mm 0.5 \
  --softening 0.01 --max-time-s 4 --seed 4 > /dev/null
"$ct" synth "$tmp/p10/scene.json" --out "$out/pour-a10" $render > /dev/null
"$ct" dem --out "$tmp/sph" --shape sphere --d-mm 9.5 --count 24 --per-release 6 --tube-diameter-mm 40 \
  --voxel-mm 0.5 --softening 0.01 --max-time-s 4 --seed 5 > /dev/null
"$ct" synth "$tmp/sph/scene.json" --out "$out/spheres" $render > /dev/null
rm -f "$out"/*/report.json
du -sh "$out"/*/ | sed 's|'"$out"'/||'
