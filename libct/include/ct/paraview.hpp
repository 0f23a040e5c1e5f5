// ParaView-readable files of one scan's measurement: legacy VTK (ASCII "# vtk DataFile Version 4.2", POLYDATA),
// which ParaView, VisIt and VTK's readers open directly.
//
// particles.vtk — hexapods: one LINE per arm of the fitted pose, from the centre to the tip at L/2 along
//   (−1)^a × column ⌊a/2⌋ of R (ParaView's Tube filter with radius d/2 shows the solid); spheres: one VERTEX at the
//   centre. CELL_DATA: particle_id, arm (−1 for a sphere), theta_sum_deg (NaN without bends), overlap,
//   bend_of_arm_deg (the largest |θ| of the arm's four pairs; NaN without bends), radius_vox (d/2, or the sphere's
//   fitted radius), cluster (1 in the rigid cluster at the first cut, 0 outside, −1 unranked or no analyses).
// contacts.vtk — one VERTEX per contact holding at the primary threshold, at its point. POINT_DATA: id_a, id_b
//   (−1: the tube wall, −2: the floor), arm_a, arm_b, gap_vox, and the unit normal (VECTORS normal, from a to b).
// skeletons.vtk — the particles' skeletons (ParticleResult::skeleton_vox, with AnalyzeParams::skeletons): POINTS the
//   skeleton voxels, particle by particle in skeletons.csv's order; one LINE per pair of 26-adjacent voxels of the
//   same particle (each pair once, in the order of its first voxel); POINT_DATA particle_id. A voxel with no
//   skeleton neighbour (an isolated one) is a point without a cell, which ParaView does not draw.
// Coordinates: (x, y, z) in voxels of the volume (the tables' convention); scale by the voxel size for mm.
// Non-finite values are written as "nan" (VTK's reader accepts it).
#pragma once
#include <string>

#include "ct/particle.hpp"
#include "ct/pipeline.hpp"

namespace ct {

std::string particles_vtk(const Analysis& a, const StarShape& shape, double voxel_mm);
std::string contacts_vtk(const Analysis& a);
std::string skeletons_vtk(const Analysis& a);

}  // namespace ct
