"""Writes the hand-built scenes of data-synthetic/ (single, bent, pairs) as ct-scene JSON files.

Called by regenerate.sh; deterministic (no randomness, fixed float formatting). Units: mm, degrees.
  single: one straight hexapod, alpha = 3.3, d = 10 voxels, in general orientation.
  bent:   three alpha = 6.7 hexapods (d = 10 voxels) with arms bent as circular arcs by 2, 4 and 8 degrees.
  pairs:  five pairs of alpha = 6.7 hexapods (d = 8 voxels) whose arms cross at right angles with surface gaps of
          0 (touching), 0.5, 1, 2 and 3 voxels: particle B = particle A translated by (D, D, d + g) with D = 0.7 h,
          so A's +x arm passes under B's -y arm and A's +y arm under B's -x arm at axis distance d + g.
"""
import json, math, sys

def rot(axis, deg):
    x, y, z = axis; n = math.sqrt(x*x + y*y + z*z); x, y, z = x/n, y/n, z/n
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg)); C = 1 - c
    return [[c + x*x*C, x*y*C - z*s, x*z*C + y*s],
            [y*x*C + z*s, c + y*y*C, y*z*C - x*s],
            [z*x*C - y*s, z*y*C + x*s, c + z*z*C]]

def scene(shape_zyx, voxel_mm, shapes, particles, meta):
    return {"format": "ct-scene", "version": 1,
            "volume": {"shape": shape_zyx, "voxel_mm": voxel_mm, "origin_mm": [0.0, 0.0, 0.0]},
            "shapes": shapes, "particles": particles, "meta": meta}

def write(path, s):
    with open(path, "w") as f:
        json.dump(s, f, indent=1, sort_keys=True)
        f.write("\n")

out = sys.argv[1]
vox = 0.3  # d = 3 mm = 10 voxels

# single
c = 0.5 * 47 * vox
write(f"{out}/single.json", scene([48, 48, 48], vox, [{"kind": "hexapod", "d_mm": 3.0, "L_mm": 9.9}],
      [{"id": 0, "shape": 0, "centre_mm": [c + 0.037, c - 0.051, c + 0.023], "rotation": rot([1, 2, 3], 37.0)}],
      {"what": "one straight hexapod, alpha 3.3, d = 10 voxels"}))

# bent: three particles along x, each with two arms bent in different planes
parts = []
for n, tip in enumerate([2.0, 4.0, 8.0]):
    parts.append({"id": n, "shape": 0, "centre_mm": [(37.5 + 75 * n) * vox, 37.5 * vox, 37.5 * vox],
                  "rotation": rot([0.3, -0.5, 0.8], 20.0 + 25 * n),
                  "bends": [{"arm": 0, "tip_angle_deg": tip, "bend_dir_body": [0.0, 1.0, 0.0], "start_mm": 1.5},
                            {"arm": 3, "tip_angle_deg": -tip / 2, "bend_dir_body": [0.0, 0.0, 1.0], "start_mm": 1.5},
                            {"arm": 4, "tip_angle_deg": tip, "bend_dir_body": [0.6, 0.8, 0.0], "start_mm": 0.0}]})
write(f"{out}/bent.json", scene([76, 76, 226], vox, [{"kind": "hexapod", "d_mm": 3.0, "L_mm": 20.1}], parts,
      {"what": "three alpha 6.7 hexapods with arcs of 2, 4, 8 degrees at the tip"}))

# pairs
vp = 0.375  # d = 3 mm = 8 voxels
d, L = 3.0, 20.1
h = 0.5 * (L - d)
D = 0.7 * h
parts = []
gaps_vox = [0.0, 0.5, 1.0, 2.0, 3.0]
for n, g in enumerate(gaps_vox):
    a = [(27 + 70 * n) * vp, 27 * vp, 27 * vp]
    b = [a[0] + D, a[1] + D, a[2] + d + g * vp]
    parts.append({"id": 2 * n, "shape": 0, "centre_mm": a, "rotation": rot([0, 0, 1], 0.0)})
    parts.append({"id": 2 * n + 1, "shape": 0, "centre_mm": b, "rotation": rot([0, 0, 1], 0.0)})
write(f"{out}/pairs.json", scene([66, 72, 352], vp, [{"kind": "hexapod", "d_mm": d, "L_mm": L}], parts,
      {"what": "pairs of alpha 6.7 hexapods crossing at right angles, surface gaps in voxels", "gaps_vox": gaps_vox}))
