// The container tube, found from the volume itself: its axis and inner / outer
// wall radii; a mask that drops the wall (and everything outside the inner
// wall) from binarized slabs, so that particles touching the wall separate from
// it; and the radial geometry for wall contacts.
//
// Method (find_tube), on `sample_slices` z-slices evenly spaced through the
// volume (slice ⌊(s + ½)·nz / S⌋, s = 0..S−1; only those slices are read):
//   1. Outer circle from the binarized slice (value > threshold): the first and
//   last foreground voxel of every row
//      and of every column (extreme points not on the volume border). Inside a
//      tube every particle is inside the wall, so these points lie on the
//      tube's outer surface. Kåsa's algebraic circle fit (I. Kåsa, IEEE Trans.
//      Instrum. Meas. 25 (1976) 8–14) as the start, then the geometric
//      (orthogonal-distance) circle fit by Levenberg–Marquardt, points beyond
//      max(3σ, 1 voxel) rejected (σ = 1.4826 · median |residual|) and refitted
//      until stable.
//   2. Radial grey profiles from that centre (rays = clamp(⌈2π·r_out⌉, 64,
//   1024), bilinear samples every ¼ voxel
//      from r_out + 4 inward): the outer edge is the first crossing of the mid
//      level m = (wall + background) / 2 coming from outside, the inner edge
//      the next crossing below m going further in, each located by linear
//      interpolation between samples (the half-coverage iso-line of a blurred
//      step is its surface). Background = median of the slice's voxels ≤
//      threshold; wall = median over rays of the profile maximum in the outer 3
//      voxels of the wall, then refined to the median grey of the wall's middle
//      where the wall is > 3 voxels thick. No grey-level order is assumed
//      between the wall and the particles: the ring SHAPE is the cue. A
//      particle touching the inner wall delays (or removes) that ray's inner
//      crossing: such rays are outliers of step 3.
//   3. Per slice, the geometric fit of two CONCENTRIC circles (centre, r_in,
//   r_out) to the outer and inner edge
//      points, by LM with the same robust rejection. The slice shows a ring
//      when: ≥ `min_ray_fraction` of the rays (with the outer edge inside the
//      volume: at least half of all rays) give an inlier outer edge, and as
//      many an inlier inner edge; the rms residual ≤ `max_slice_rms_vox`; r_in
//      ≥ `min_inner_radius_vox`; r_out − r_in ≥ `min_wall_vox`.
//   4. The axis: total-least-squares line through the ring centres (centroid +
//   principal eigenvector). Then ONE
//      geometric fit of two coaxial cylinders (axis point, axis direction,
//      r_in, r_out: 6 parameters) to every inlier edge point of every ring
//      slice, by LM with the robust rejection (so a tilted axis — elliptic
//      sections — is exact; the per-slice circles only start it). The residual
//      is the distance of a point from the axis minus the radius.
//   5. A split cell (TubeFit::upper): when the ring centres sit on two lines rather than one — the best split of the
//      ring slices in z (at least 3 ring slices on each side) leaves at most a quarter of the one line's
//      Σ min(d², 1) over the centres' distances d (clipped: a slice at the split holds both rings) and the two
//      lines are more than 1 voxel apart at the split — each side gets its own coaxial-cylinder fit (the
//      radii of the lower side are kept; the upper's must agree within 1 voxel), and the split height is refined by
//      reading the slices between the two ring slices that bracket it (each goes to the side whose axis its ring
//      centre is nearer; slices without a ring leave the split at the midpoint of what is known).
//   6. The radii from the median radial profile: the ring slices' voxels within 4 voxels of the wall, binned by
//      their distance from the fitted axis (¼-voxel bins), each bin's median grey, fitted by least squares with a
//      blurred wall between two backgrounds, b_in + (w − b_in)·Φ((r − r_in)/σ) − (w − b_out)·Φ((r − r_out)/σ). The
//      crossings of step 2 lie inside a faint wall under noise (its noisy samples fall below the mid level early, and
//      the wall level from noisy maxima lies high); the profile's noise averages out before the fit. Kept
//      (edge_sigma_vox = σ > 0) when the wall is resolved (r_out − r_in ≥ 1.5σ), its step within a factor 2 of the
//      crossings' and each radius within 0.75 voxel of the crossings', σ in (0.1, 5); else the crossings' radii stay.
//   7. Noisy crossings: when no tube is found (steps 1–6 with TubeOptions::ray_average = 0), the search runs once more
//      with each ray's profile averaged over the noisy_ray_average rays on either side of it (about 17 voxels of arc at
//      the wall; the radial edges of a circular wall stay where they are, the noise is averaged): under a CNR of 3–4
//      with correlated noise the single-ray crossings scatter by a voxel, above max_rms_vox (tuning scenes t25 / t26
//      of bench/validation: the coaxial fit's rms 1.05 / 0.97 voxel, 0.80 with 4 rays a side, 0.62 / 0.52 with 8).
//      TubeFit::ray_average records it.
// No tube (nullopt) when: fewer than max(min_ring_slices, ⌈min_ring_fraction ·
// S⌉) sampled slices show a ring, or the 3D fit ends with rms > max_rms_vox,
// r_in < min_inner_radius_vox or a wall thinner than min_wall_vox. A volume
// without a tube costs S slice reads and one pass over each (no profile is cast
// when the extreme points do not lie on a circle). Empty, constant or saturated
// volumes give nullopt. Limits: the axis within ~15° of z (sections are fitted
// as circles first; the cylinder fit then takes the tilt), the outer wall at
// least half visible in the ring slices, the tube's outer surface the outermost
// foreground of the slice (nothing bright outside the tube).
//
// Conventions:
//   * foreground = value > threshold. Positions (x, y, z) are voxel
//   coordinates, voxel [i, j, k] centred at
//     (x, y, z) = (k, j, i). Geometry is computed in the PHYSICAL frame: a
//     point's physical coordinates are (x·sx, y·sy, z·sz) / sx, i.e. lengths in
//     units of the x voxel size — "_vox" lengths below are such units (plain
//     voxels for isotropic data); the _mm fields are the same lengths in mm.
//   * axis_dir is a unit vector in the physical frame with z component ≥ 0;
//   axis_point_vox is the axis' point in
//     the volume's middle slice z = (nz − 1)/2 (voxel coordinates; for an axis
//     ⟂ z, the point nearest the centre).
//   * the tube is taken as infinite along its axis (the mask applies to every
//   slice).
// Memory: one slice of the input (2 bytes/voxel of a slice) plus profiles (step 6: 4 bytes per voxel of the wall's
// band in the ring slices);
// mask_tube works in place, O(1) extra.
#pragma once
#include <Eigen/Core>
#include <cstdint>
#include <optional>

#include "ct/io/reader.hpp"
#include "ct/threshold.hpp"
#include "ct/volume.hpp"

namespace ct {

struct TubeOptions {
  index_t sample_slices = 16;       // S: slices read (fewer when nz < S)
  index_t min_ring_slices = 3;      // a tube needs at least this many ring slices ...
  double min_ring_fraction = 0.25;  // ... and at least this fraction of the sampled ones
  double min_ray_fraction = 0.5;    // per slice: fraction of the rays with inlier outer and inner edges
  double max_slice_rms_vox = 1.5;   // per slice: rms of the concentric-circle fit
                                    // (a tilted axis adds to it)
  double max_rms_vox = 0.75;        // final coaxial-cylinder fit
  double min_inner_radius_vox = 4.0;
  double min_wall_vox = 1.0;
  int ray_average = 0;        // step 2: each ray's profile averaged with this many rays on either side (0: none)
  int noisy_ray_average = 8;  // step 7: with ray_average 0 and no tube found, once more with this (0: no retry)
  void validate() const;  // ParameterError naming the option
};

struct TubeFit {
  Eigen::Vector3d axis_point_vox = Eigen::Vector3d::Zero();  // on the axis, in the middle slice (see above)
  Eigen::Vector3d axis_dir = Eigen::Vector3d::UnitZ();       // unit, physical frame, z ≥ 0
  double inner_radius_vox = 0,
         outer_radius_vox = 0;  // units of the x voxel size
  double inner_radius_mm = 0, outer_radius_mm = 0;
  double rms_residual_vox = 0;  // rms distance of the inlier edge points from their cylinder
  index_t slices_used = 0;      // ring slices in the final fit
  int ray_average = 0;          // the rays averaged with this many on either side (step 7; 0: none)
  index_t slices_sampled = 0;   // slices read
  index_t edge_points = 0;      // inlier edge points in the final fit
  double wall_level = 0;        // grey of the wall: the profile fit's plateau (step 6), else the ring slices' median
  double background_level = 0;  // median grey of the background (voxels ≤ threshold)
  // σ of the wall's blurred edges when the radii come from the fit of the ring slices' median radial profile (see
  // tube.cpp, step 6); 0 when that fit was not kept and the radii are the edge crossings'.
  double edge_sigma_vox = 0;
  Spacing spacing{};            // of the volume (defines the physical frame)
  // A split shear cell after shearing: above z = split_z_vox (voxel z) the tube is a second one of the same radii
  // whose axis is offset (the top tube moved by the shear); none = one tube. Every geometry function below uses the
  // segment of the point's z.
  struct Segment {
    Eigen::Vector3d axis_point_vox = Eigen::Vector3d::Zero();  // in the slice z = split_z_vox
    Eigen::Vector3d axis_dir = Eigen::Vector3d::UnitZ();
  };
  std::optional<Segment> upper;
  double split_z_vox = 0;
};

// Finds the tube in a volume of 8- or 16-bit integers (InputError otherwise,
// naming the source). Reads only min(options.sample_slices, nz) slices.
// threshold: foreground = value > threshold (the segmentation's Otsu t).
std::optional<TubeFit> find_tube(io::SlabReader &reader, std::uint16_t threshold, const TubeOptions &options = {});

// Distance of a point (voxel coordinates) from the tube axis, in x-voxel units
// (physical frame).
double tube_radial_distance_vox(const TubeFit &tube, const Eigen::Vector3d &p_vox);
// Clearance to the inner wall: inner_radius − radial distance (> 0 inside the
// bore, ≤ 0 in or beyond the wall).
inline double tube_wall_clearance_vox(const TubeFit &tube, const Eigen::Vector3d &p_vox) {
  return tube.inner_radius_vox - tube_radial_distance_vox(tube, p_vox);
}
// Cylindrical coordinates of a point: radial distance, axial coordinate from
// axis_point (along axis_dir), both in x-voxel units, and the outward unit
// normal of the wall there (physical frame, ⟂ axis; for a point on the axis an
// arbitrary unit vector ⟂ axis).
struct TubeCoordinates {
  double radial_vox = 0, axial_vox = 0;
  Eigen::Vector3d outward = Eigen::Vector3d::UnitX();
};
TubeCoordinates tube_coordinates(const TubeFit &tube, const Eigen::Vector3d &p_vox);

// Zeroes every voxel of `slab` whose centre is at radial distance ≥
// inner_radius_vox − margin_vox from the axis (the wall, what lies outside it,
// and a band of margin_vox inside it). `slab` holds slices z0 .. z0 + nz − 1 of
// the volume the tube was found in (its own offset is ignored; y, x are the
// volume's). Per row the kept voxels are one interval, solved from the
// quadratic radial distance; the decision equals tube_radial_distance_vox(...)
// < inner − margin up to rounding. ParameterError when margin_vox is not finite
// or inner − margin ≤ 0.
void mask_tube(const TubeFit &tube, double margin_vox, VolumeView<std::uint8_t> slab, index_t z0);

// The grey histogram of the tube's bore — the voxels mask_tube keeps (radial distance < inner − margin_vox) in the
// slices above z_min_vox — from at most `sample_slices` slices evenly spaced over those (slice ⌊z_lo + (s + ½)·n / S⌋,
// only they are read): the air and particles without the container, whose grey level says nothing about the
// particles' threshold. Empty (65 536 zero bins) when no slice lies above z_min_vox.
Histogram bore_histogram(io::SlabReader &reader, const TubeFit &tube, double margin_vox, double z_min_vox,
                         index_t sample_slices = 64);

}  // namespace ct
