// Example: the whole per-scan pipeline of libct from your own program.
//
//   analyze_file VOLUME D_MM L_MM
//
// opens a CT volume (.raw with its .json sidecar, .tif/.tiff, a TIFF-slice folder, .h5, Nikon .vol), runs
// ct::analyze — Otsu binarization, distance-transform erosion, connected components, template matching of the
// hexapod (or sphere) for each pose, arm fits and bend angles, local-threshold contacts and the rigid-cluster
// analyses — and prints one line per particle and the run report (each stage run or skipped, its wall time and peak
// memory). Coordinates are voxels (x, y, z), x the fastest axis of the file.
#include <cstdio>
#include <cstdlib>
#include <exception>

#include <ct/error.hpp>
#include <ct/io/reader.hpp>
#include <ct/pipeline.hpp>
#include <ct/report.hpp>

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: %s VOLUME D_MM L_MM   (arm diameter and tip-to-tip span in mm; L = D for spheres)\n",
                 argv[0]);
    return 2;
  }
  try {
    ct::AnalyzeParams p;                        // defaults: the paper's settings (ct/pipeline.hpp)
    p.segment.d_mm = std::atof(argv[2]);
    p.segment.L_mm = std::atof(argv[3]);
    p.segment.tube = ct::TubeMode::auto_detect;  // find and mask the container if there is one
    p.validate();                                // ct::ParameterError naming the parameter
    auto reader = ct::io::open_volume(argv[1]);  // ct::InputError naming the file
    ct::RunReport report;
    const ct::Analysis a = ct::analyze(*reader, p, report);
    std::printf("%zu particles\n", a.particles.size());
    std::printf("%4s %9s %9s %9s %9s %12s\n", "id", "x_vox", "y_vox", "z_vox", "overlap", "theta_sum_deg");
    for (const ct::ParticleResult& r : a.particles)
      std::printf("%4d %9.3f %9.3f %9.3f %9.3f %12.3f\n", r.id, r.pose.centre_vox.x(), r.pose.centre_vox.y(),
                  r.pose.centre_vox.z(), r.overlap, r.bends ? r.bends->theta_sum_deg : 0.0);
    if (a.contacts) std::printf("%zu contact candidates tested\n", a.contacts->contacts.size());
    if (a.analyses && !a.analyses->clusters.empty()) {
      const ct::ClusterStats& c = a.analyses->clusters.front().stats;  // the paper's 14 % cut
      std::printf("rigid cluster (top 14 %% by theta): %zu particles, <Z> %.2f, <Z>_C %.2f, <Z>_O %.2f\n",
                  c.n_cluster, c.mean_z, c.mean_z_cluster, c.mean_z_other);
    }
    std::printf("%s", report.table().c_str());
  } catch (const std::exception& e) {
    std::fprintf(stderr, "analyze_file: %s\n", e.what());
    return 1;
  }
  return 0;
}
