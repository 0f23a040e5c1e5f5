// Random non-overlapping packings of one particle shape in a box: quick scenes with known poses when a poured (DEM)
// packing is not needed — the embedded demo, benchmarks, tests of single stages.
//
// Random sequential addition: centres uniform in the box shrunk by `margin_mm` (+ the particle's reach, so no particle
// is cut by the volume faces unless margin < 0), orientations uniform on SO(3) (normalised Gaussian quaternions),
// accepted when every arm capsule stays at least `min_gap_mm` away (surface to surface) from every capsule already
// placed (exact segment–segment distances). Deterministic for a seed.
#pragma once
#include <cstdint>

#include "ct/particle.hpp"
#include "ct/synth/scene.hpp"

namespace ct::synth {

struct RandomPackingParams {
  Shape volume_shape{64, 64, 64};  // (nz, ny, nx) of the volume to render
  double voxel_mm = 0.1;
  StarShape shape = StarShape::hexapod(1.0, 3.3);
  int count = 10;
  double min_gap_mm = 0.0;    // surface-to-surface clearance between particles
  double margin_mm = 0.0;     // clearance between particles and the volume faces
  std::uint64_t seed = 1;
  int max_attempts_per_particle = 20000;
};

// Throws ParameterError (naming the parameter) for a bad parameter, and when `count` particles cannot be placed in
// count × max_attempts_per_particle attempts (the message says how many were).
Scene random_packing(const RandomPackingParams& p);

}  // namespace ct::synth
