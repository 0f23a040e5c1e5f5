// Spheres the segmentation lost, found in the grey values the fitted spheres leave unexplained.
//
// Polydisperse packings lose their smallest spheres before any fit: at d = 0.75 of the nominal, blurred (σ 1–1.5
// voxel, or a heavy-tailed PSF) and binarized at a threshold above the mid level, a sphere's foreground reaches only
// 2.2–3.7 voxels from its centre (held-out h102, h109: true radii 4.3–4.7), less than the erosion radius d/3 = 3.7,
// so it leaves no core, or a core of a few voxels joined to a neighbour's through their contact. No erosion or
// split can see it; its grey can.
//
// Model (the fitted spheres' own, template_match.hpp, with the levels of the fits around it):
//   m(x) = b + Δ · min(1, Σ_j Φ(−(|x − c_j| − r_j) / σ_e))
//   ρ(x) = g(x) − m(x) on the voxels not excluded (0 on the excluded ones: the container, the crop's unfitted parts)
// ρ smoothed by a Gaussian of σ_s (separable, truncated at ⌈3σ_s⌉, zero beyond the crop) is a matched filter for a
// missing ball: a ball of radius R blurred by σ_e keeps P(χ₃ < R / √(σ_s² + σ_e²)) of Δ at its centre (R = 4.4,
// σ_s = 2, σ_e = 1.04: 0.72 Δ), while white noise of σ_n keeps σ_n / (2^{3/2} π^{3/4} σ_s^{3/2}) (σ_s = 2: σ_n / 19) and a
// fitted sphere whose radius is off by δ leaves a shell of δ Δ (smoothed: ~δ Δ / 2). A seed is a local maximum of
// the smoothed ρ (26-neighbourhood; ties to the first in raster order) of at least min_fraction · Δ that lies
// farther than r_j + margin_vox from every fitted centre. The caller fits a sphere from each seed and keeps the new
// ones (ct::analyze, AnalyzeParams::missed_spheres).
//
// Conventions: points (x, y, z) in voxels of the volume (the crop's offset added), voxel [i, j, k] at
// (x, y, z) = (k, j, i); distances in x-voxel units (isotropic voxels: the pipeline's spheres). Memory: one float
// copy of the crop (4 bytes per crop voxel) and one line. Deterministic (no threads inside).
#pragma once
#include <Eigen/Core>
#include <span>
#include <vector>

#include "ct/volume.hpp"

namespace ct {

struct FittedBall {
  Eigen::Vector3d centre_vox = Eigen::Vector3d::Zero();
  double radius_vox = 0;
};

struct ResidualBlobOptions {
  double edge_sigma_vox = 1.04;   // σ_e of the fits (template_match.hpp edge_sigma_vox)
  double smooth_sigma_vox = 2.0;  // σ_s of the matched filter
  double min_fraction = 0.5;      // a seed's smoothed residual, in units of Δ
  double margin_vox = 1.0;        // a seed lies farther than r_j + margin from every fitted centre
  void validate() const;          // ParameterError naming the field
};

// The seeds of `grey` (a crop, offset = its corner) as above, in raster order; `excluded` (nonzero: left out) is
// empty or of the crop's shape; `balls` every fitted sphere that may reach into the crop; b = background_level,
// Δ = contrast > 0. ParameterError for bad options, a contrast ≤ 0 or not finite, or an `excluded` of another shape.
std::vector<Eigen::Vector3d> residual_blobs(VolumeView<const std::uint16_t> grey, MaskView excluded,
                                            std::span<const FittedBall> balls, double background_level,
                                            double contrast, const ResidualBlobOptions& options = {});

}  // namespace ct
