#include "ct/denoise.hpp"

#include <fmt/core.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "ct/error.hpp"

namespace ct {

namespace {
io::VolumeInfo smoothed_info(const io::VolumeInfo& base, double sigma) {
  if (!(std::isfinite(sigma) && sigma > 0))
    throw ParameterError(fmt::format("denoise sigma_vox = {} must be finite and > 0", sigma));
  if (base.dtype != DType::u16 && base.dtype != DType::u8)
    throw InputError(fmt::format("'{}' holds {} voxels; denoising takes 8- or 16-bit integer CT data", base.source,
                                 dtype_name(base.dtype)));
  io::VolumeInfo i = base;
  i.dtype = DType::u16;
  i.detail = fmt::format("{}{}Gaussian σ = {} voxel", base.detail, base.detail.empty() ? "" : ", ", sigma);
  return i;
}
}  // namespace

std::vector<float> binomial5_smoothed_slice(const std::uint16_t* g, index_t ny, index_t nx) {
  static constexpr float w[5] = {1.f / 16, 4.f / 16, 6.f / 16, 4.f / 16, 1.f / 16};
  std::vector<float> a(static_cast<std::size_t>(ny * nx)), b(a.size());
  for (index_t j = 0; j < ny; ++j)
    for (index_t k = 0; k < nx; ++k) {
      float v = 0;
      for (int q = -2; q <= 2; ++q) v += w[q + 2] * float(g[j * nx + std::clamp<index_t>(k + q, 0, nx - 1)]);
      a[std::size_t(j * nx + k)] = v;
    }
  for (index_t j = 0; j < ny; ++j)
    for (index_t k = 0; k < nx; ++k) {
      float v = 0;
      for (int q = -2; q <= 2; ++q) v += w[q + 2] * a[std::size_t(std::clamp<index_t>(j + q, 0, ny - 1) * nx + k)];
      b[std::size_t(j * nx + k)] = v;
    }
  return b;
}

GaussianSmoothedReader::GaussianSmoothedReader(io::SlabReader& base, double sigma_vox)
    : SlabReader(smoothed_info(base.info(), sigma_vox)), base_(base), sigma_(sigma_vox) {
  const int h = static_cast<int>(std::ceil(3 * sigma_vox));
  kernel_.resize(std::size_t(2 * h + 1));
  double s = 0;
  for (int i = -h; i <= h; ++i) s += kernel_[std::size_t(i + h)] = float(std::exp(-0.5 * i * i / (sigma_vox * sigma_vox)));
  for (float& k : kernel_) k = float(double(k) / s);
}

void GaussianSmoothedReader::read_impl(index_t z0, index_t n, void* dst) {
  const Shape sh = info_.shape;
  const index_t h = static_cast<index_t>(kernel_.size() / 2), ny = sh.ny, nx = sh.nx, plane = ny * nx;
  const index_t a = std::max<index_t>(0, z0 - h), b = std::min(sh.nz, z0 + n + h);
  const VolumeView<const std::uint16_t> in = in_.read(base_, a, b - a);
  const float* k = kernel_.data();
  // along x, then y (each slice of the read), then z (the n slices asked for); the buffers kept from read to read
  if (t1_.size() < std::size_t((b - a) * plane)) t1_.resize(std::size_t((b - a) * plane)), t2_.resize(t1_.size());
  float* t1 = t1_.data();
  float* t2 = t2_.data();
#pragma omp parallel for schedule(static)
  for (index_t r = 0; r < (b - a) * ny; ++r) {
    const std::uint16_t* row = in.data() + r * nx;
    float* out = t1 + r * nx;
    for (index_t x = 0; x < nx; ++x) {
      float s = 0;
      for (index_t d = -h; d <= h; ++d) s += k[d + h] * float(row[std::clamp<index_t>(x + d, 0, nx - 1)]);
      out[x] = s;
    }
  }
#pragma omp parallel for schedule(static)
  for (index_t r = 0; r < (b - a) * ny; ++r) {
    const index_t i = r / ny, j = r % ny;
    float* out = t2 + r * nx;
    for (index_t x = 0; x < nx; ++x) {
      float s = 0;
      for (index_t d = -h; d <= h; ++d) s += k[d + h] * t1[std::size_t(i * plane + std::clamp<index_t>(j + d, 0, ny - 1) * nx + x)];
      out[x] = s;
    }
  }
  auto* o = static_cast<std::uint16_t*>(dst);
#pragma omp parallel for schedule(static)
  for (index_t r = 0; r < n * ny; ++r) {
    const index_t i = r / ny, j = r % ny, z = z0 + i;
    std::uint16_t* out = o + r * nx;
    for (index_t x = 0; x < nx; ++x) {
      float s = 0;
      for (index_t d = -h; d <= h; ++d) {
        const index_t zz = std::clamp<index_t>(z + d, 0, sh.nz - 1) - a;  // replicated at the volume's faces
        s += k[d + h] * t2[std::size_t(zz * plane + j * nx + x)];
      }
      out[x] = static_cast<std::uint16_t>(std::clamp(std::lround(s), 0L, 65535L));
    }
  }
}

}  // namespace ct
