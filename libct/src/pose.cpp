#include "ct/pose.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <numeric>
#include <string>
#include <vector>

#include "ct/error.hpp"

namespace ct {

namespace {

struct Dir {
  Eigen::Vector3d u;  // unit direction from the centre
  double w;           // weight: distance from the centre (mm)
};

Eigen::Vector3d principal_axis(const Eigen::Matrix3d& A) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(A);
  return es.eigenvectors().col(2);  // largest eigenvalue last
}

Eigen::Vector3d any_orthogonal(const Eigen::Vector3d& a) {
  const Eigen::Vector3d t = std::abs(a.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  return a.cross(t).normalized();
}

// Hexapod: three ± axes from the far directions.
Eigen::Matrix3d hexapod_axes(const std::vector<Dir>& dirs, int rounds) {
  // Seeds: the farthest direction, then the farthest roughly orthogonal one.
  std::size_t i1 = 0;
  for (std::size_t i = 1; i < dirs.size(); ++i)
    if (dirs[i].w > dirs[i1].w) i1 = i;
  Eigen::Vector3d a1 = dirs[i1].u, a2 = Eigen::Vector3d::Zero();
  double best = -1.0;
  for (const Dir& d : dirs)
    if (std::abs(d.u.dot(a1)) < 0.5 && d.w > best) best = d.w, a2 = d.u;
  if (best < 0) a2 = any_orthogonal(a1);
  a2 = (a2 - a2.dot(a1) * a1).normalized();
  Eigen::Matrix3d R;
  R << a1, a2, a1.cross(a2);
  for (int round = 0; round < rounds; ++round) {
    std::array<Eigen::Matrix3d, 3> S;
    std::array<double, 3> mass{};
    for (auto& s : S) s.setZero();
    for (const Dir& d : dirs) {
      const Eigen::Vector3d c = (R.transpose() * d.u).cwiseAbs();
      int k = 0;
      if (c[1] > c[k]) k = 1;
      if (c[2] > c[k]) k = 2;
      S[k] += d.w * d.u * d.u.transpose();
      mass[k] += d.w;
    }
    Eigen::Matrix3d M;
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d a = mass[k] > 0 ? principal_axis(S[k]) : Eigen::Vector3d(R.col(k));
      if (a.dot(R.col(k)) < 0) a = -a;  // keep the previous sign so the frame stays right-handed
      M.col(k) = a;
    }
    R = nearest_rotation(M);
  }
  return R;
}

// Other star shapes: cluster into n directions, then the best assignment to the body arms.
Eigen::Matrix3d star_axes(const std::vector<Dir>& dirs, const StarShape& s, int rounds) {
  const int n = s.n_arms();
  if (n > 8)
    throw ParameterError("initial_pose: star shapes with more than 8 arms (" + std::to_string(n) +
                         ") are not supported unless they are hexapods");
  // Farthest-point seeds among the directions (angular), starting from the farthest voxel.
  std::vector<Eigen::Vector3d> c;
  std::size_t i1 = 0;
  for (std::size_t i = 1; i < dirs.size(); ++i)
    if (dirs[i].w > dirs[i1].w) i1 = i;
  c.push_back(dirs[i1].u);
  while (int(c.size()) < n) {
    double far = -2.0;
    Eigen::Vector3d pick = c[0];
    for (const Dir& d : dirs) {
      double nearest = -2.0;  // largest cosine to an existing seed
      for (const auto& x : c) nearest = std::max(nearest, d.u.dot(x));
      if (-nearest > far) far = -nearest, pick = d.u;
    }
    c.push_back(pick);
  }
  std::vector<Eigen::Vector3d> sum(n);
  std::vector<double> mass(n);
  for (int round = 0; round < rounds; ++round) {
    std::fill(sum.begin(), sum.end(), Eigen::Vector3d::Zero());
    std::fill(mass.begin(), mass.end(), 0.0);
    for (const Dir& d : dirs) {
      int k = 0;
      for (int m = 1; m < n; ++m)
        if (d.u.dot(c[m]) > d.u.dot(c[k])) k = m;
      sum[k] += d.w * d.u;
      mass[k] += d.w;
    }
    for (int k = 0; k < n; ++k)
      if (mass[k] > 0 && sum[k].norm() > 0) c[k] = sum[k].normalized();
  }
  std::vector<int> perm(n);
  std::iota(perm.begin(), perm.end(), 0);
  double best = 1e300;
  Eigen::Matrix3d bestR = Eigen::Matrix3d::Identity();
  do {
    Eigen::Matrix3d B = Eigen::Matrix3d::Zero();
    for (int a = 0; a < n; ++a) B += mass[perm[a]] * c[perm[a]] * s.arms[a].transpose();
    const Eigen::Matrix3d R = nearest_rotation(B);
    double cost = 0;
    for (int a = 0; a < n; ++a) cost += mass[perm[a]] * (R * s.arms[a] - c[perm[a]]).squaredNorm();
    if (cost < best) best = cost, bestR = R;
  } while (std::next_permutation(perm.begin(), perm.end()));
  return bestR;
}

}  // namespace

bool is_hexapod_arm_set(const StarShape& s) {
  if (s.n_arms() != 6) return false;
  for (int k = 0; k < 3; ++k) {
    if ((s.arms[2 * k] + s.arms[2 * k + 1]).norm() > 1e-9) return false;
    for (int m = k + 1; m < 3; ++m)
      if (std::abs(s.arms[2 * k].dot(s.arms[2 * m])) > 1e-9) return false;
  }
  return true;
}

Eigen::Matrix3d nearest_rotation(const Eigen::Matrix3d& M) {
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(M, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
  D(2, 2) = (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0 ? -1.0 : 1.0;
  return svd.matrixU() * D * svd.matrixV().transpose();
}

Pose initial_pose(MaskView core, Offset lo, const StarShape& shape, const Spacing& sp, const InitialPoseOptions& opt) {
  if (!(sp.x_mm > 0 && sp.y_mm > 0 && sp.z_mm > 0)) throw ParameterError("initial_pose: spacing must be positive");
  if (!(opt.far_fraction >= 0 && opt.far_fraction < 1))
    throw ParameterError("initial_pose: far_fraction must be in [0, 1), got " + std::to_string(opt.far_fraction));
  std::vector<Eigen::Vector3d> pts;  // core voxels, crop coordinates
  for (index_t i = 0; i < core.nz(); ++i)
    for (index_t j = 0; j < core.ny(); ++j) {
      const std::uint8_t* r = core.row(i, j);
      index_t k = 0;
      for (; k < core.nx(); ++k) {
        if (k + 8 <= core.nx()) {  // skip empty 8-byte words (a core fills a few % of its box)
          std::uint64_t word;
          std::memcpy(&word, r + k, 8);
          if (word == 0) {
            k += 7;
            continue;
          }
        }
        if (r[k]) pts.emplace_back(double(k), double(j), double(i));
      }
    }
  if (pts.empty()) throw ParameterError("initial_pose: the core crop holds no foreground voxel");
  Eigen::Vector3d c_local = Eigen::Vector3d::Zero();
  for (const auto& p : pts) c_local += p;
  c_local /= double(pts.size());
  Pose pose;
  pose.centre_vox = c_local + Eigen::Vector3d(double(lo.x), double(lo.y), double(lo.z));
  if (shape.is_sphere()) return pose;

  // Far voxels: distance from the centroid in mm.
  const Eigen::Vector3d s(sp.x_mm, sp.y_mm, sp.z_mm);
  double dmax = 0;
  for (auto& p : pts) {
    p = (p - c_local).cwiseProduct(s);
    dmax = std::max(dmax, p.norm());
  }
  std::vector<Dir> dirs;
  const double dfar = opt.far_fraction * dmax;
  for (const auto& p : pts) {
    const double d = p.norm();
    if (d >= dfar && d > 0) dirs.push_back({p / d, d});
  }
  if (dirs.empty()) return pose;  // a single voxel: no direction information
  pose.R = is_hexapod_arm_set(shape) ? hexapod_axes(dirs, opt.rounds) : star_axes(dirs, shape, opt.rounds);
  return pose;
}

double rotation_angle_deg(const Eigen::Matrix3d& A, const Eigen::Matrix3d& B) {
  const Eigen::Matrix3d M = A * B.transpose();
  // Robust angle: atan2(|axis·sin|, cos) from the antisymmetric and symmetric parts.
  const Eigen::Vector3d v(M(2, 1) - M(1, 2), M(0, 2) - M(2, 0), M(1, 0) - M(0, 1));
  const double c = 0.5 * (M.trace() - 1.0);
  return std::atan2(0.5 * v.norm(), c) * 180.0 / M_PI;
}

namespace {
// The 48 signed permutation matrices.
const std::array<Eigen::Matrix3d, 48>& signed_permutations() {
  static const std::array<Eigen::Matrix3d, 48> all = [] {
    std::array<Eigen::Matrix3d, 48> out;
    std::array<int, 3> p{0, 1, 2};
    int m = 0;
    do {
      for (int signs = 0; signs < 8; ++signs) {
        Eigen::Matrix3d P = Eigen::Matrix3d::Zero();
        for (int c = 0; c < 3; ++c) P(p[c], c) = (signs >> c) & 1 ? -1.0 : 1.0;
        out[m++] = P;
      }
    } while (std::next_permutation(p.begin(), p.end()));
    return out;
  }();
  return all;
}
}  // namespace

Eigen::Matrix3d align_hexapod_axes(const Eigen::Matrix3d& R_found, const Eigen::Matrix3d& R_ref) {
  const double det = R_found.determinant() * R_ref.determinant();
  double best = 1e300;
  Eigen::Matrix3d out = R_found;
  for (const auto& P : signed_permutations()) {
    if (P.determinant() * det < 0) continue;
    const Eigen::Matrix3d Q = R_found * P;
    const double a = rotation_angle_deg(Q, R_ref);
    if (a < best) best = a, out = Q;
  }
  return out;
}

double orientation_error_deg(const Eigen::Matrix3d& R_found, const Eigen::Matrix3d& R_true) {
  return rotation_angle_deg(align_hexapod_axes(R_found, R_true), R_true);
}

}  // namespace ct
