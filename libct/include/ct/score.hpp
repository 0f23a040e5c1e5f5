// Scoring a measurement against ground truth: the numbers quoted in the issues' targets.
#pragma once
#include <cstdint>
#include <vector>

#include <Eigen/Dense>

namespace ct {

struct Percentiles {
  double median = 0, p95 = 0, max = 0;
};
// Median, 95th percentile (nearest rank) and maximum; zeros for an empty list.
Percentiles percentiles(std::vector<double> v);

struct CentreMatch {
  std::vector<std::pair<int, int>> pairs;  // (truth index, found index), one-to-one
  std::vector<int> missed;                 // truth without a match (recall failures)
  std::vector<int> spurious;               // found without a match (false particles)
  std::vector<double> error;               // |found − truth| per pair, same order as pairs
  Percentiles error_stats;
  double recall() const;
  double precision() const;
};
// One-to-one matching of points (voxels): pairs closer than max_dist, taken greedily in increasing distance (ties
// broken by truth index, then found index), so the result is deterministic and optimal when matches are unambiguous.
CentreMatch match_centres(const std::vector<Eigen::Vector3d>& truth, const std::vector<Eigen::Vector3d>& found,
                          double max_dist);

}  // namespace ct
