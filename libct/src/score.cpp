#include "ct/score.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <tuple>

#include "ct/particle.hpp"

namespace ct {

Percentiles percentiles(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  auto rank = [&](double q) {
    const auto r = static_cast<std::size_t>(std::ceil(q * double(v.size())));
    return v[std::min(v.size() - 1, r == 0 ? 0 : r - 1)];
  };
  const std::size_t n = v.size();
  const double median = n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
  return {median, rank(0.95), v.back()};
}

double CentreMatch::recall() const {
  const double t = double(pairs.size() + missed.size());
  return t > 0 ? double(pairs.size()) / t : 1.0;
}
double CentreMatch::precision() const {
  const double f = double(pairs.size() + spurious.size());
  return f > 0 ? double(pairs.size()) / f : 1.0;
}

CentreMatch match_centres(const std::vector<Eigen::Vector3d>& truth, const std::vector<Eigen::Vector3d>& found,
                          double max_dist) {
  std::vector<std::tuple<double, int, int>> cand;
  for (int t = 0; t < int(truth.size()); ++t)
    for (int f = 0; f < int(found.size()); ++f) {
      const double d = (truth[t] - found[f]).norm();
      if (d < max_dist) cand.emplace_back(d, t, f);
    }
  std::sort(cand.begin(), cand.end());
  std::vector<char> tu(truth.size(), 0), fu(found.size(), 0);
  CentreMatch m;
  for (const auto& [d, t, f] : cand)
    if (!tu[t] && !fu[f]) {
      tu[t] = fu[f] = 1;
      m.pairs.emplace_back(t, f);
      m.error.push_back(d);
    }
  for (int t = 0; t < int(truth.size()); ++t)
    if (!tu[t]) m.missed.push_back(t);
  for (int f = 0; f < int(found.size()); ++f)
    if (!fu[f]) m.spurious.push_back(f);
  m.error_stats = percentiles(m.error);
  return m;
}

std::array<int, 6> hexapod_arm_map(const Eigen::Matrix3d& R_found, const Eigen::Matrix3d& R_true) {
  std::array<int, 6> map{};
  for (int a = 0; a < 6; ++a) {
    const Eigen::Vector3d ut = (a % 2 ? -1.0 : 1.0) * R_true.col(a / 2);
    int best = 0;
    double best_dot = -2;
    for (int b = 0; b < 6; ++b) {
      const double d = ut.dot((b % 2 ? -1.0 : 1.0) * R_found.col(b / 2));
      if (d > best_dot) best_dot = d, best = b;
    }
    map[a] = best;
  }
  return map;
}

std::array<double, 12> bends_in_true_order(const std::array<double, 12>& found, const std::array<int, 6>& map) {
  std::array<double, 12> out{};
  for (int q = 0; q < 12; ++q) {
    const int a = map[kHexapodArmPairs[q].first], b = map[kHexapodArmPairs[q].second];
    out[q] = std::numeric_limits<double>::quiet_NaN();  // the map was not a symmetry: no pair
    for (int r = 0; r < 12; ++r) {
      const auto [x, y] = kHexapodArmPairs[r];
      if ((x == a && y == b) || (x == b && y == a)) out[q] = found[r];
    }
  }
  return out;
}

}  // namespace ct
