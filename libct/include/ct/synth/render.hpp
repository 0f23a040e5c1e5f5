// Renderer: a scene (synth/scene.hpp) → a CT-like volume, slab by slab.
//
// The grey model, applied in this order (every imperfection is a parameter; 0 SKIPS the step, it is not computed):
//   1. coverage  — for every voxel (a unit cube centred at its voxel coordinates) the fraction f_p covered by the
//      particles (union of all particles) and the fraction f_w covered by the walls (tubes, the floor slab), the
//      particles taking precedence where they overlap a wall. Method: k³ stratified sub-voxels (k =
//      `coverage_subsamples`), each contributing a linear signed-distance ramp of width 1/k: clamp(½ − k·sd, 0, 1),
//      sd in voxels. Voxels whose centre is farther than √3/2 voxel from every surface are exactly 0 or 1 (the
//      signed distances are 1-Lipschitz) and are not sub-sampled. Error against the exact volume: the ramp is
//      unbiased for planes; on a convex surface of radii R1, R2 it adds ≈ (area) · H · δ²/12 (δ = 1/k voxel,
//      H the mean curvature), e.g. +δ²/(4R²) relative for a sphere of radius R voxels: 6e-4 for k = 4, R = 5;
//      measured in test_render (d = 10 voxels, k = 4): hexapods α = 1.5, 3.3, 10 within −0.020 … +0.034 %, sphere
//      +0.052 … +0.067 % (k = 1, the plain ramp: +0.2 … +1.2 %).
//   2. levels    — v = background + (particle − background)·f_p + (wall − background)·f_w.
//   3. blur      — Gaussian PSF, σ = `blur_sigma_vox`: separable, sampled Gaussian truncated at ⌈3σ⌉ and normalised
//      to sum 1; the halo of ⌈3σ⌉ voxels around the slab (in x, y and z, also beyond the volume's faces: the
//      scene continues there) is rendered and cropped, so a slab equals the same slices of a whole render.
//   4. background — cupping: + `cupping_amplitude` · (ρ/ρ_max)², ρ the distance from the ring axis (below);
//      gradient: + g · (p − volume centre), g = `background_gradient` (grey per voxel along x, y, z).
//   5. rings     — around the ring axis (the first tube's axis if any, else the line x = (nx−1)/2, y = (ny−1)/2
//      along z): + `ring_amplitude` · a_m for ρ in radial bin m = ⌊ρ / ring_width_vox⌋, with a_m = ±1 (random
//      sign) on a fraction `ring_fraction` of the bins (chosen from the seed) and 0 elsewhere.
//   6. photon noise — v ← Poisson(v·N)/N, N = `photons_per_level` (counts per grey level; v < 0 is taken as 0).
//   7. Gaussian noise — v ← v + σ_n · N(0, 1), σ_n = `noise_sigma`.
//   8. (uint16 output) round to nearest and clamp to [0, 65535].
// Random numbers are counter based: the draws of voxel [i, j, k] come from a SplitMix64-style hash of
// (seed, stream, linear index (i·ny + j)·nx + k of the WHOLE volume, draw number), so they are identical for any
// slab size and any thread count.
//
// Coordinates: voxel [i, j, k] is centred at voxel coordinates (x, y, z) = (k, j, i); lab mm are mapped through
// scene.volume (to_vox / to_mm). Work per primitive (an arm, or a sphere) is limited to its bounding box; the
// primitives are binned per slice and per row. OpenMP over rows.
#pragma once
#include <cstdint>
#include <functional>

#include <Eigen/Dense>

#include "ct/synth/scene.hpp"
#include "ct/volume.hpp"

namespace ct::synth {

struct RenderParams {
  // grey levels (reconstructed attenuation, arbitrary units; acrylic is denser than polypropylene)
  double background_level = 6000.0;
  double particle_level = 26000.0;  // polypropylene
  double wall_level = 34000.0;      // acrylic tube (and the floor slab)
  int coverage_subsamples = 4;      // k per axis (k³ sub-voxels in surface voxels); ≥ 1
  double blur_sigma_vox = 0.0;      // Gaussian PSF σ (voxels); 0 skips
  double cupping_amplitude = 0.0;   // grey at ρ = ρ_max (positive: brighter rim); 0 skips
  double cupping_radius_vox = 0.0;  // ρ_max; 0 = the first tube's outer radius, else half the smaller of nx, ny
  Eigen::Vector3d background_gradient = Eigen::Vector3d::Zero();  // grey per voxel along (x, y, z); 0 skips
  double ring_amplitude = 0.0;      // grey; 0 skips
  double ring_width_vox = 1.0;      // radial width of a ring bin
  double ring_fraction = 0.1;       // fraction of the bins carrying a ring
  double photons_per_level = 0.0;   // Poisson noise: counts per grey level; 0 skips
  double noise_sigma = 0.0;         // additive Gaussian noise σ (grey); 0 skips
  std::uint64_t seed = 0;
};

// Throws ParameterError for a blur σ, noise σ, photons_per_level, cupping_radius_vox or ring_fraction that is
// negative or not finite, a ring_fraction > 1, ring_width_vox ≤ 0, k outside [1, 64], or a non-finite amplitude or gradient (amplitudes
// may be negative). The render functions call it, and throw ParameterError too for a z range [z0, z0 + n) outside
// the volume.
void validate_render_params(const RenderParams& p);

// Slices [z0, z0 + n) of the rendered volume (steps 1–7), shape (n, ny, nx), offset {z0, 0, 0}, spacing voxel_mm.
Volume<float> render_slab_f32(const Scene& scene, const RenderParams& params, index_t z0, index_t n);
// The same, rounded and clamped to uint16 (step 8).
Volume<std::uint16_t> render_slab(const Scene& scene, const RenderParams& params, index_t z0, index_t n);
// Particle coverage f_p only (step 1), slices [z0, z0 + n). Its sum is the rendered particle volume in voxels.
Volume<float> render_coverage(const Scene& scene, const RenderParams& params, index_t z0, index_t n);
// Wall coverage f_w only (step 1).
Volume<float> render_wall_coverage(const Scene& scene, const RenderParams& params, index_t z0, index_t n);
// Ground-truth labels: 1 + the index in scene.particles of the particle whose solid contains the voxel centre
// (strictly: signed distance < 0; the one with the smallest signed distance when several do, the first found on an
// exact tie), 0 for none. ParameterError for a z range outside the volume.
Volume<std::uint32_t> render_labels(const Scene& scene, index_t z0, index_t n);

// Renders the whole volume in slabs of `slab_slices` and hands each (in z order) to `sink`; the caller streams it
// to a writer. Peak memory ≈ two float copies of the halo'd slab ((slab + 2R) × (ny + 2R) × (nx + 2R), R = ⌈3σ⌉)
// plus the slab's float and uint16 output: e.g. 1500² × 16 slices, σ = 1 → about 0.7 GB by this count, 0.93 GB
// peak RSS measured (whole process, 30 hexapods and a tube).
// ParameterError for slab_slices < 1.
void render_volume(const Scene& scene, const RenderParams& params, index_t slab_slices,
                   const std::function<void(const Volume<std::uint16_t>&)>& sink);

// One particle alone (for accuracy tests and benchmarks): a cube of side ⌈2 × bounding radius / voxel⌉ + 10 voxels,
// the particle (shape 0, rotation R, these bends) centred in it and moved by offset_vox (e.g. a random sub-voxel
// shift), rendered whole with `params`. The scene gives the truth (to_vox, true_bend_angles_deg).
struct Alone {
  Scene scene;
  Volume<std::uint16_t> grey;
  Eigen::Vector3d centre_vox = Eigen::Vector3d::Zero();
};
Alone render_alone(const StarShape& shape, const Eigen::Matrix3d& R, const std::vector<ArmBend>& bends,
                   double voxel_mm, const Eigen::Vector3d& offset_vox, const RenderParams& params);

// The counter-based generator behind the noise (exposed for tests): a uniform in (0, 1) and a standard normal
// for (seed, stream, index, draw).
double counter_uniform(std::uint64_t seed, std::uint64_t stream, std::uint64_t index, std::uint64_t draw);
double counter_normal(std::uint64_t seed, std::uint64_t stream, std::uint64_t index, std::uint64_t draw);
// A Poisson(λ) variate from the counter-based stream of (seed, stream, index) (inversion for λ < 10, Hörmann's
// PTRS transformed rejection otherwise; both exact).
std::uint64_t counter_poisson(double lambda, std::uint64_t seed, std::uint64_t stream, std::uint64_t index);

}  // namespace ct::synth
