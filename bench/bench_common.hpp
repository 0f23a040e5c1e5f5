// Shared by the benchmarks: a deterministic synthetic hexapod packing as a 16-bit CT-like volume, .npy output for
// the peer scripts, and the peak resident set size of this process.
#pragma once
#include <sys/resource.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <fstream>
#include <random>
#include <string>

#include <Eigen/Dense>

#include "ct/volume.hpp"

namespace ct::bench {

inline double peak_rss_bytes() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_maxrss) * 1024.0;
}

// CPU seconds (user + system) of this process, all threads.
inline double cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * double(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

// n³ voxels of hexapods (three orthogonal capsules of diameter d_vox and span L_vox) at random poses, no overlap
// check; grey 10000 background, 30000 particle, a one-voxel linear partial-volume ramp, Gaussian noise σ = 1500.
inline Volume<std::uint16_t> hexapod_volume(index_t n, double d_vox = 12.0, double L_vox = 40.0,
                                            std::uint64_t seed = 42) {
  Volume<std::uint16_t> v(Shape{n, n, n}, std::uint16_t(0));
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double r = 0.5 * d_vox, h = 0.5 * (L_vox - d_vox);
  // Aim for about 15 % solid: a hexapod's volume ≈ 3·π r² (2h) + (4/3)π r³ minus overlaps.
  const double vp = 3.0 * M_PI * r * r * 2.0 * h;
  const int count = std::max(1, int(0.15 * double(n) * double(n) * double(n) / vp));
  Volume<float> cover(Shape{n, n, n}, 0.0f);
  for (int p = 0; p < count; ++p) {
    Eigen::Vector3d c(u(rng) * double(n), u(rng) * double(n), u(rng) * double(n));
    Eigen::Quaterniond q(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
    q.normalize();
    const Eigen::Matrix3d R = q.toRotationMatrix();
    const double ext = h + r + 1;
    const index_t i0 = std::max<index_t>(0, index_t(c.z() - ext)), i1 = std::min<index_t>(n, index_t(c.z() + ext) + 1);
    const index_t j0 = std::max<index_t>(0, index_t(c.y() - ext)), j1 = std::min<index_t>(n, index_t(c.y() + ext) + 1);
    const index_t k0 = std::max<index_t>(0, index_t(c.x() - ext)), k1 = std::min<index_t>(n, index_t(c.x() + ext) + 1);
#pragma omp parallel for schedule(static)
    for (index_t i = i0; i < i1; ++i)
      for (index_t j = j0; j < j1; ++j)
        for (index_t k = k0; k < k1; ++k) {
          const Eigen::Vector3d b = R.transpose() * (Eigen::Vector3d(double(k), double(j), double(i)) - c);
          double dist = 1e9;
          for (int a = 0; a < 3; ++a) {
            Eigen::Vector3d q2 = Eigen::Vector3d::Zero();  // closest point of the arm's axis segment
            q2[a] = std::max(-h, std::min(h, b[a]));
            dist = std::min(dist, (b - q2).norm() - r);
          }
          const float cov = float(std::clamp(0.5 - dist, 0.0, 1.0));
          float& x = cover(i, j, k);
          x = std::max(x, cov);
        }
  }
  std::mt19937_64 nrng(seed + 1);
  std::normal_distribution<double> noise(0.0, 1500.0);
  for (index_t m = 0; m < v.size(); ++m)
    v[m] = std::uint16_t(std::clamp(10000.0 + 20000.0 * cover[m] + noise(nrng), 0.0, 65535.0));
  return v;
}

template <class T>
void write_npy(const std::string& file, const Volume<T>& v, const char* descr) {
  char h[256];
  std::snprintf(h, sizeof h, "{'descr': '%s', 'fortran_order': False, 'shape': (%lld, %lld, %lld), }", descr,
                (long long)v.nz(), (long long)v.ny(), (long long)v.nx());
  std::string header = h;
  header.append((64 - (10 + header.size() + 1) % 64) % 64, ' ');
  header.push_back('\n');
  std::ofstream f(file, std::ios::binary);
  f.write("\x93NUMPY\x01\x00", 8);
  const std::uint16_t hl = std::uint16_t(header.size());
  f.write(reinterpret_cast<const char*>(&hl), 2);
  f.write(header.data(), std::streamsize(header.size()));
  f.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.bytes()));
}

}  // namespace ct::bench
