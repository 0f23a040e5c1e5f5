#include "ct/junction_seeds.hpp"

#include <algorithm>
#include <cmath>
#include <array>
#include <numeric>

#include "ct/error.hpp"
#include "ct/pose.hpp"
#include "gaussian_blur.hpp"

namespace ct {

std::vector<JunctionSeed> junction_seeds(MaskView core, const JunctionSeedOptions& opt) {
  if (!(opt.sigma_vox > 0) || !(opt.separation_vox >= 0) || !(opt.min_score_fraction >= 0) || opt.max_seeds < 1)
    throw ParameterError("junction_seeds: sigma_vox > 0, separation_vox ≥ 0, min_score_fraction ≥ 0 and "
                         "max_seeds ≥ 1 are required");
  const index_t nz = core.nz(), ny = core.ny(), nx = core.nx();
  const index_t n = nz * ny * nx;
  std::vector<float> a(static_cast<std::size_t>(n));  // the mask, contiguous (the view may be strided)
  for (index_t i = 0; i < nz; ++i)
    for (index_t j = 0; j < ny; ++j)
      for (index_t k = 0; k < nx; ++k) a[std::size_t((i * ny + j) * nx + k)] = core(i, j, k) != 0;
  std::vector<char> in(a.begin(), a.end());
  detail::gaussian_blur(a, nz, ny, nx, opt.sigma_vox);
  struct Scored {
    float score;
    index_t index;
  };
  std::vector<Scored> voxels;
  for (index_t q = 0; q < n; ++q)
    if (in[std::size_t(q)]) voxels.push_back({a[std::size_t(q)], q});
  std::stable_sort(voxels.begin(), voxels.end(), [](const Scored& x, const Scored& y) { return x.score > y.score; });
  std::vector<JunctionSeed> seeds;
  const Offset lo = core.offset();
  for (const Scored& v : voxels) {
    if (!seeds.empty() && double(v.score) < opt.min_score_fraction * seeds.front().score) break;
    const index_t k = v.index % nx, j = (v.index / nx) % ny, i = v.index / (nx * ny);
    const Eigen::Vector3d c(double(k + lo.x), double(j + lo.y), double(i + lo.z));
    const bool apart = std::all_of(seeds.begin(), seeds.end(), [&](const JunctionSeed& s) {
      return (s.centre_vox - c).norm() > opt.separation_vox;
    });
    if (!apart) continue;
    seeds.push_back({c, double(v.score)});
    if (int(seeds.size()) == opt.max_seeds) break;
  }
  return seeds;
}

std::optional<Eigen::Matrix3d> hexapod_axes_at(MaskView core, const Eigen::Vector3d& centre_vox, const Spacing& sp,
                                               const AxesOptions& opt) {
  if (!(opt.inner_vox >= 0 && opt.outer_vox > opt.inner_vox) || !(opt.cone_deg > 0 && opt.cone_deg < 45) ||
      opt.axis_trials < 1 || opt.rounds < 0 || opt.max_directions < 12)
    throw ParameterError("hexapod_axes_at: 0 ≤ inner_vox < outer_vox, cone_deg in (0, 45), axis_trials ≥ 1, "
                         "rounds ≥ 0 and max_directions ≥ 12 are required");
  const Offset lo = core.offset();
  std::vector<Eigen::Vector3d> dirs;
  for (index_t i = 0; i < core.nz(); ++i)
    for (index_t j = 0; j < core.ny(); ++j)
      for (index_t k = 0; k < core.nx(); ++k) {
        if (!core(i, j, k)) continue;
        const Eigen::Vector3d d(double(k + lo.x) - centre_vox.x(), double(j + lo.y) - centre_vox.y(),
                                double(i + lo.z) - centre_vox.z());
        const double r = d.norm();
        if (r < opt.inner_vox || r > opt.outer_vox) continue;
        dirs.push_back(Eigen::Vector3d(d.x() * sp.x_mm, d.y() * sp.y_mm, d.z() * sp.z_mm).normalized());
      }
  if (dirs.size() < 12) return std::nullopt;
  if (dirs.size() > std::size_t(opt.max_directions)) {  // every stride-th, evenly
    std::vector<Eigen::Vector3d> kept;
    const double stride = double(dirs.size()) / double(opt.max_directions);
    for (int q = 0; q < opt.max_directions; ++q) kept.push_back(dirs[std::size_t(q * stride)]);
    dirs.swap(kept);
  }
  const double c = std::cos(opt.cone_deg * M_PI / 180.0);
  const double ortho = std::sin(10.0 * M_PI / 180.0);  // |a₁ · a₂| below: within 10° of orthogonal
  auto support = [&](const Eigen::Matrix3d& A) {
    index_t n = 0;
    for (const Eigen::Vector3d& u : dirs) n += (A.transpose() * u).cwiseAbs().maxCoeff() >= c;
    return n;
  };
  index_t best = -1;
  Eigen::Matrix3d A = Eigen::Matrix3d::Identity();
  const std::size_t step = std::max<std::size_t>(1, dirs.size() / std::size_t(opt.axis_trials));
  for (std::size_t p = 0; p < dirs.size(); p += step) {
    const Eigen::Vector3d& a1 = dirs[p];
    std::vector<std::size_t> second;
    for (std::size_t q = 0; q < dirs.size(); ++q)
      if (std::abs(dirs[q].dot(a1)) < ortho) second.push_back(q);
    const std::size_t step2 = std::max<std::size_t>(1, second.size() / std::size_t(opt.axis_trials));
    for (std::size_t s = 0; s < second.size(); s += step2) {
      const Eigen::Vector3d a2 = (dirs[second[s]] - dirs[second[s]].dot(a1) * a1).normalized();
      Eigen::Matrix3d T;
      T.col(0) = a1;
      T.col(1) = a2;
      T.col(2) = a1.cross(a2);
      const index_t n = support(T);
      if (n > best) best = n, A = T;
    }
  }
  if (best < 0) return std::nullopt;
  for (int round = 0; round < opt.rounds; ++round) {
    std::array<Eigen::Matrix3d, 3> S{Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero(), Eigen::Matrix3d::Zero()};
    for (const Eigen::Vector3d& u : dirs) {
      const Eigen::Vector3d p = (A.transpose() * u).cwiseAbs();
      Eigen::Index k = 0;
      if (p.maxCoeff(&k) >= c) S[std::size_t(k)] += u * u.transpose();
    }
    Eigen::Matrix3d B = A;
    for (int k = 0; k < 3; ++k) {
      if (S[std::size_t(k)].trace() <= 0) continue;
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(S[std::size_t(k)]);
      Eigen::Vector3d v = es.eigenvectors().col(2);
      if (v.dot(A.col(k)) < 0) v = -v;  // each axis keeps its sign: det stays +1
      B.col(k) = v;
    }
    A = nearest_rotation(B);
  }
  return A;
}

}  // namespace ct
