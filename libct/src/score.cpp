#include "ct/score.hpp"

#include <algorithm>
#include <cmath>
#include <tuple>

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

}  // namespace ct
