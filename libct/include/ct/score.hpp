// Scoring a measurement against ground truth: the numbers quoted in the issues' targets.
#pragma once
#include <array>
#include <cstdint>
#include <vector>

#include <Eigen/Dense>

namespace ct {

struct Percentiles {
  double median = 0, p95 = 0, max = 0;
};
// Median (the middle value; the mean of the two middle ones for an even count), 95th percentile (nearest rank:
// the ⌈0.95 n⌉-th smallest) and maximum; zeros for an empty list. The list must not hold NaN (it is sorted as is).
Percentiles percentiles(std::vector<double> v);

struct CentreMatch {
  std::vector<std::pair<int, int>> pairs;  // (truth index, found index), one-to-one
  std::vector<int> missed;                 // truth without a match (recall failures)
  std::vector<int> spurious;               // found without a match (false particles)
  std::vector<double> error;               // |found − truth| per pair, same order as pairs
  Percentiles error_stats;
  double recall() const;     // matched / (matched + missed); 1 when there is no truth
  double precision() const;  // matched / (matched + spurious); 1 when nothing was found
};
// One-to-one matching of points (voxels): pairs closer than max_dist, taken greedily in increasing distance (ties
// broken by truth index, then found index), so the result is deterministic and optimal when matches are unambiguous.
CentreMatch match_centres(const std::vector<Eigen::Vector3d>& truth, const std::vector<Eigen::Vector3d>& found,
                          double max_dist);

// Hexapod arm correspondence between a found pose and a true one: for each true arm a (direction (−1)^a × column
// ⌊a/2⌋ of R_true) the found arm whose direction (from R_found) is closest to it (largest dot product; ties: the
// lower arm). Not forced one-to-one. A found rotation is defined only up
// to the hexapod's symmetry, so arm numbers differ; with this map, found bend angles can be compared pair by pair.
std::array<int, 6> hexapod_arm_map(const Eigen::Matrix3d& R_found, const Eigen::Matrix3d& R_true);
// The found bend angles (kHexapodArmPairs order of the found arms) re-ordered into the true arms' pair order with
// hexapod_arm_map's map (θ is symmetric in its two arms; orthogonal pairs map to orthogonal pairs). A true pair
// whose mapped arms are not one of the 12 pairs (the map is not a symmetry, e.g. two arms mapped to one) gets NaN.
std::array<double, 12> bends_in_true_order(const std::array<double, 12>& found_bend_deg, const std::array<int, 6>& map);

}  // namespace ct
