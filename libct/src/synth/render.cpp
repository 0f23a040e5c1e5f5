// Renderer: scene → CT-like volume. Model, order of steps, coverage method and its error: see ct/synth/render.hpp.
#include "ct/synth/render.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <vector>

#include <fmt/core.h>

#include "ct/error.hpp"

namespace ct::synth {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// Half the voxel diagonal: |sd(centre)| ≥ this ⇒ the voxel is entirely on one side (sd is 1-Lipschitz).
constexpr double kT = 0.8660254037844387 + 1e-9;

enum : std::uint64_t { kStreamGauss = 1, kStreamPoisson = 2, kStreamRings = 3 };

inline std::uint64_t mix64(std::uint64_t z) {
  z += 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

inline std::uint64_t hash4(std::uint64_t seed, std::uint64_t stream, std::uint64_t index, std::uint64_t draw) {
  std::uint64_t h = mix64(seed ^ mix64(stream * 0x632be59bd9b4e019ULL + 0x1234567ULL));
  h = mix64(h ^ index);
  return mix64(h ^ (draw * 0xd1b54a32d192ed03ULL + 0x8cb92ba72f3d8dd7ULL));
}

// One primitive: the points within radius r (voxels) of a centreline starting at c (an arm, or a single point for
// a sphere), with its voxel bounding box (inclusive, grown by kT).
struct Prim {
  Eigen::Vector3d c;
  ArmCurve curve;  // lab frame, voxel units; h = 0 for a ball
  double r = 0;
  int particle = 0;
  index_t x0, x1, y0, y1, z0, z1;
  double sd(const Eigen::Vector3d& p) const { return curve.distance_mm(p - c) - r; }
};

struct Walls {
  struct T {
    Eigen::Vector3d A, u;
    double ri, ro;
    bool ext = false;
    double t0 = 0, t1 = 0;
  };
  std::vector<T> tubes;
  bool floor = false;
  double ztop = 0, zbot = 0;
  bool any() const { return floor || !tubes.empty(); }
  double sd(const Eigen::Vector3d& p) const {
    double best = kInf;
    for (const auto& t : tubes) {
      const Eigen::Vector3d q = p - t.A;
      const double s = q.dot(t.u);
      const double rho = (q - s * t.u).norm();
      double d = std::max(t.ri - rho, rho - t.ro);
      if (t.ext) d = std::max(d, std::max(t.t0 - s, s - t.t1));
      best = std::min(best, d);
    }
    if (floor) best = std::min(best, std::max(p.z() - ztop, zbot - p.z()));
    return best;
  }
};

struct Prepared {
  std::vector<Prim> prims;
  Walls walls;
};

Prepared prepare(const Scene& s) {
  validate_scene(s);
  Prepared P;
  const double vx = s.volume.voxel_mm;
  for (std::size_t ip = 0; ip < s.particles.size(); ++ip) {
    const auto& p = s.particles[ip];
    const StarShape& sh = s.shapes[static_cast<std::size_t>(p.shape)];
    const Eigen::Vector3d c = s.volume.to_vox(p.centre_mm);
    const double r = sh.radius_mm() / vx;
    auto add = [&](ArmCurve cv) {
      Prim q;
      q.c = c;
      q.r = r;
      q.particle = static_cast<int>(ip);
      // to the lab frame, voxel units
      cv.a = p.R * cv.a;
      cv.n = p.R * cv.n;
      cv.h_mm /= vx;
      cv.start_mm /= vx;
      q.curve = cv;
      Eigen::Vector3d lo = Eigen::Vector3d::Zero(), hi = Eigen::Vector3d::Zero();
      const int m = cv.straight() ? 1 : 64;
      double slack = 0;
      if (!cv.straight()) {
        lo = hi = cv.point(cv.start_mm);
        const double dth = cv.phi_rad / m;
        slack = cv.arc_radius_mm() * (1 - std::cos(0.5 * dth)) + 1e-9;  // chord-to-arc sagitta
      }
      for (int i = 0; i <= m; ++i) {
        const Eigen::Vector3d pt =
            cv.straight() ? (i == 0 ? Eigen::Vector3d::Zero() : cv.tip())
                          : cv.point(cv.start_mm + (cv.h_mm - cv.start_mm) * i / m);
        lo = lo.cwiseMin(pt);
        hi = hi.cwiseMax(pt);
      }
      lo = lo.cwiseMin(Eigen::Vector3d::Zero());
      hi = hi.cwiseMax(Eigen::Vector3d::Zero());
      const double g = r + kT + slack;
      q.x0 = static_cast<index_t>(std::ceil(c.x() + lo.x() - g));
      q.x1 = static_cast<index_t>(std::floor(c.x() + hi.x() + g));
      q.y0 = static_cast<index_t>(std::ceil(c.y() + lo.y() - g));
      q.y1 = static_cast<index_t>(std::floor(c.y() + hi.y() + g));
      q.z0 = static_cast<index_t>(std::ceil(c.z() + lo.z() - g));
      q.z1 = static_cast<index_t>(std::floor(c.z() + hi.z() + g));
      P.prims.push_back(q);
    };
    if (sh.is_sphere()) {
      ArmCurve ball;
      ball.h_mm = 0;
      ball.start_mm = 0;
      add(ball);
    } else {
      for (int a = 0; a < sh.n_arms(); ++a)
        add(arm_curve(sh, a, p.bends.empty() ? nullptr : &p.bends[static_cast<std::size_t>(a)]));
    }
  }
  for (const auto& t : s.tubes) {
    Walls::T w;
    w.A = s.volume.to_vox(t.axis_point_mm);
    w.u = t.axis_dir.normalized();
    w.ri = t.inner_radius_mm / vx;
    w.ro = t.outer_radius_mm / vx;
    w.ext = t.extent_mm.has_value();
    if (w.ext) {
      w.t0 = t.extent_mm->first / vx;
      w.t1 = t.extent_mm->second / vx;
    }
    P.walls.tubes.push_back(w);
  }
  if (s.floor && s.floor->thickness_mm > 0) {
    P.walls.floor = true;
    P.walls.ztop = (s.floor->z_mm - s.volume.origin_mm.z()) / vx;
    P.walls.zbot = P.walls.ztop - s.floor->thickness_mm / vx;
  }
  return P;
}

// A box of voxels [z0, z0+nz) × [y0, y0+ny) × [x0, x0+nx) (voxel indices, may lie outside the volume).
struct Box {
  index_t z0, y0, x0, nz, ny, nx;
  index_t size() const { return nz * ny * nx; }
};

// Coverage of the box: fp (particles) and, when fw != nullptr, fw (walls), both laid out (nz, ny, nx).
void coverage_box(const Prepared& P, const Box& b, int k, float* fp, float* fw) {
  // bin the primitives per slice of the box
  std::vector<std::vector<int>> slice(static_cast<std::size_t>(b.nz));
  for (std::size_t q = 0; q < P.prims.size(); ++q) {
    const Prim& pr = P.prims[q];
    if (pr.y1 < b.y0 || pr.y0 >= b.y0 + b.ny || pr.x1 < b.x0 || pr.x0 >= b.x0 + b.nx) continue;
    const index_t za = std::max(pr.z0, b.z0), zb = std::min(pr.z1, b.z0 + b.nz - 1);
    for (index_t z = za; z <= zb; ++z) slice[static_cast<std::size_t>(z - b.z0)].push_back(static_cast<int>(q));
  }
  const bool walls = fw != nullptr && P.walls.any();
  const double dk = 1.0 / k;
  std::vector<double> off(static_cast<std::size_t>(k));
  for (int a = 0; a < k; ++a) off[static_cast<std::size_t>(a)] = (a + 0.5) * dk - 0.5;
  auto ramp = [k](double sd) { return std::clamp(0.5 - k * sd, 0.0, 1.0); };
  const double inv_k3 = 1.0 / (double(k) * k * k);

#pragma omp parallel
  {
    std::vector<double> sdc(static_cast<std::size_t>(b.nx));
    std::vector<std::pair<index_t, int>> near;
    std::vector<index_t> cnt(static_cast<std::size_t>(b.nx) + 1);
    std::vector<int> bucket;
    std::vector<int> row;
#pragma omp for collapse(2) schedule(dynamic, 4)
    for (index_t iz = 0; iz < b.nz; ++iz)
      for (index_t iy = 0; iy < b.ny; ++iy) {
        const index_t z = b.z0 + iz, y = b.y0 + iy;
        row.clear();
        for (int q : slice[static_cast<std::size_t>(iz)]) {
          const Prim& pr = P.prims[static_cast<std::size_t>(q)];
          if (y >= pr.y0 && y <= pr.y1) row.push_back(q);
        }
        std::fill(sdc.begin(), sdc.end(), kInf);
        near.clear();
        for (int q : row) {
          const Prim& pr = P.prims[static_cast<std::size_t>(q)];
          const index_t xa = std::max(pr.x0, b.x0), xb = std::min(pr.x1, b.x0 + b.nx - 1);
          for (index_t x = xa; x <= xb; ++x) {
            const double d = pr.sd(Eigen::Vector3d(double(x), double(y), double(z)));
            double& s = sdc[static_cast<std::size_t>(x - b.x0)];
            if (d < s) s = d;
            if (d < kT) near.emplace_back(x - b.x0, q);
          }
        }
        // bucket the near primitives by x (stable: primitive order kept)
        std::fill(cnt.begin(), cnt.end(), 0);
        for (const auto& e : near) ++cnt[static_cast<std::size_t>(e.first) + 1];
        for (index_t x = 0; x < b.nx; ++x) cnt[static_cast<std::size_t>(x) + 1] += cnt[static_cast<std::size_t>(x)];
        bucket.resize(near.size());
        {
          std::vector<index_t> pos(cnt.begin(), cnt.end() - 1);
          for (const auto& e : near) bucket[static_cast<std::size_t>(pos[static_cast<std::size_t>(e.first)]++)] = e.second;
        }
        float* rp = fp + (iz * b.ny + iy) * b.nx;
        float* rw = fw ? fw + (iz * b.ny + iy) * b.nx : nullptr;
        for (index_t ix = 0; ix < b.nx; ++ix) {
          const double sp = sdc[static_cast<std::size_t>(ix)];
          const Eigen::Vector3d pc(double(b.x0 + ix), double(y), double(z));
          const double sw = walls ? P.walls.sd(pc) : kInf;
          const bool p_in = sp <= -kT, p_out = sp >= kT, w_in = sw <= -kT, w_out = sw >= kT;
          if (p_in) {
            rp[ix] = 1.0f;
            if (rw) rw[ix] = 0.0f;
            continue;
          }
          if (p_out && (w_out || w_in)) {
            rp[ix] = 0.0f;
            if (rw) rw[ix] = w_in ? 1.0f : 0.0f;
            continue;
          }
          const int* nb = bucket.data() + cnt[static_cast<std::size_t>(ix)];
          const index_t nn = cnt[static_cast<std::size_t>(ix) + 1] - cnt[static_cast<std::size_t>(ix)];
          double ap = 0, aw = 0;
          for (int c = 0; c < k; ++c)
            for (int bb = 0; bb < k; ++bb)
              for (int a = 0; a < k; ++a) {
                const Eigen::Vector3d ps = pc + Eigen::Vector3d(off[static_cast<std::size_t>(a)],
                                                                off[static_cast<std::size_t>(bb)],
                                                                off[static_cast<std::size_t>(c)]);
                double s = kInf;
                if (!p_out)
                  for (index_t t = 0; t < nn; ++t) s = std::min(s, P.prims[static_cast<std::size_t>(nb[t])].sd(ps));
                const double wp = ramp(s);
                ap += wp;
                if (walls) {
                  const double ww = w_in ? 1.0 : w_out ? 0.0 : ramp(P.walls.sd(ps));
                  aw += std::min(ww, 1.0 - wp);
                }
              }
          rp[ix] = static_cast<float>(ap * inv_k3);
          if (rw) rw[ix] = static_cast<float>(aw * inv_k3);
        }
      }
  }
}

// A float buffer that is not zero-filled on allocation (every element is written before it is read).
struct FBuf {
  std::unique_ptr<float[]> p;
  std::size_t n = 0;
  FBuf() = default;
  explicit FBuf(std::size_t size) : p(std::make_unique_for_overwrite<float[]>(size)), n(size) {}
  float* data() const { return p.get(); }
  float& operator[](std::size_t i) const { return p[i]; }
  std::size_t size() const { return n; }
  bool empty() const { return n == 0; }
};

std::vector<double> gauss_kernel(double sigma, int R) {
  std::vector<double> w(static_cast<std::size_t>(2 * R + 1));
  double sum = 0;
  for (int t = -R; t <= R; ++t) sum += (w[static_cast<std::size_t>(t + R)] = std::exp(-0.5 * t * t / (sigma * sigma)));
  for (auto& v : w) v /= sum;
  return w;
}

// Separable blur of buf (nz, ny, nx) with halo R on every side; the interior (nz−2R, ny−2R, nx−2R) goes to out.
// `buf` is consumed (freed after the x pass) to keep the peak at about two halo'd slabs plus the output.
void blur_crop(FBuf&& buf, index_t nz, index_t ny, index_t nx, const std::vector<double>& w, int R,
               float* out) {
  const index_t oz = nz - 2 * R, oy = ny - 2 * R, ox = nx - 2 * R;
  // x pass: all z, all y, interior x  → t1 (nz, ny, ox)
  FBuf t1(static_cast<std::size_t>(nz * ny * ox));
#pragma omp parallel for collapse(2) schedule(static)
  for (index_t z = 0; z < nz; ++z)
    for (index_t y = 0; y < ny; ++y) {
      const float* src = buf.data() + (z * ny + y) * nx;
      float* dst = t1.data() + (z * ny + y) * ox;
      for (index_t x = 0; x < ox; ++x) {
        double s = 0;
        for (int t = 0; t <= 2 * R; ++t) s += w[static_cast<std::size_t>(t)] * src[x + t];
        dst[x] = static_cast<float>(s);
      }
    }
  buf = {};
  // y pass: all z, interior y → t2 (nz, oy, ox)
  FBuf t2(static_cast<std::size_t>(nz * oy * ox));
#pragma omp parallel for collapse(2) schedule(static)
  for (index_t z = 0; z < nz; ++z)
    for (index_t y = 0; y < oy; ++y) {
      float* dst = t2.data() + (z * oy + y) * ox;
      for (index_t x = 0; x < ox; ++x) {
        double s = 0;
        for (int t = 0; t <= 2 * R; ++t) s += w[static_cast<std::size_t>(t)] * t1[static_cast<std::size_t>((z * ny + y + t) * ox + x)];
        dst[x] = static_cast<float>(s);
      }
    }
  t1 = {};
  // z pass → out (oz, oy, ox)
#pragma omp parallel for collapse(2) schedule(static)
  for (index_t z = 0; z < oz; ++z)
    for (index_t y = 0; y < oy; ++y) {
      float* dst = out + (z * oy + y) * ox;
      for (index_t x = 0; x < ox; ++x) {
        double s = 0;
        for (int t = 0; t <= 2 * R; ++t) s += w[static_cast<std::size_t>(t)] * t2[static_cast<std::size_t>(((z + t) * oy + y) * ox + x)];
        dst[x] = static_cast<float>(s);
      }
    }
}

void check_range(const Scene& s, index_t z0, index_t n) {
  if (z0 < 0 || n < 0 || z0 + n > s.volume.shape.nz)
    throw ParameterError(fmt::format("render slab [{}, {}) is outside the volume's z range [0, {})", z0, z0 + n,
                                     s.volume.shape.nz));
}

}  // namespace

double counter_uniform(std::uint64_t seed, std::uint64_t stream, std::uint64_t index, std::uint64_t draw) {
  return (static_cast<double>(hash4(seed, stream, index, draw) >> 11) + 0.5) * 0x1.0p-53;
}

double counter_normal(std::uint64_t seed, std::uint64_t stream, std::uint64_t index, std::uint64_t draw) {
  const double u1 = counter_uniform(seed, stream, index, 2 * draw), u2 = counter_uniform(seed, stream, index, 2 * draw + 1);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

std::uint64_t counter_poisson(double lam, std::uint64_t seed, std::uint64_t stream, std::uint64_t index) {
  if (!(lam > 0)) return 0;
  std::uint64_t draw = 0;
  if (lam < 10) {  // Knuth's multiplication (inversion) method
    const double L = std::exp(-lam);
    std::uint64_t k = 0;
    double p = counter_uniform(seed, stream, index, draw++);
    while (p > L) {
      ++k;
      p *= counter_uniform(seed, stream, index, draw++);
    }
    return k;
  }
  // PTRS, W. Hörmann, "The transformed rejection method for generating Poisson random variables" (1993)
  const double slam = std::sqrt(lam), loglam = std::log(lam);
  const double b = 0.931 + 2.53 * slam, a = -0.059 + 0.02483 * b;
  const double invalpha = 1.1239 + 1.1328 / (b - 3.4), vr = 0.9277 - 3.6224 / (b - 2);
  for (;;) {
    const double U = counter_uniform(seed, stream, index, draw++) - 0.5;
    const double V = counter_uniform(seed, stream, index, draw++);
    const double us = 0.5 - std::abs(U);
    const double k = std::floor((2 * a / us + b) * U + lam + 0.43);
    if (us >= 0.07 && V <= vr) return static_cast<std::uint64_t>(k);
    if (k < 0 || (us < 0.013 && V > us)) continue;
    if (std::log(V) + std::log(invalpha) - std::log(a / (us * us) + b) <= -lam + k * loglam - std::lgamma(k + 1))
      return static_cast<std::uint64_t>(k);
  }
}

void validate_render_params(const RenderParams& p) {
  auto nonneg = [](double v, const char* name) {
    if (!(v >= 0) || !std::isfinite(v)) throw ParameterError(fmt::format("render parameter {} must be a finite value >= 0, found {}", name, v));
  };
  nonneg(p.blur_sigma_vox, "blur_sigma_vox");
  nonneg(p.noise_sigma, "noise_sigma");
  nonneg(p.photons_per_level, "photons_per_level");
  nonneg(p.cupping_radius_vox, "cupping_radius_vox");
  nonneg(p.ring_fraction, "ring_fraction");
  if (p.ring_fraction > 1)
    throw ParameterError(fmt::format("render parameter ring_fraction is a fraction of the bins, in [0, 1]; found {}", p.ring_fraction));
  if (!(p.ring_width_vox > 0)) throw ParameterError(fmt::format("render parameter ring_width_vox must be > 0, found {}", p.ring_width_vox));
  if (p.coverage_subsamples < 1 || p.coverage_subsamples > 64)
    throw ParameterError(fmt::format("render parameter coverage_subsamples must be in [1, 64], found {}", p.coverage_subsamples));
  if (!std::isfinite(p.cupping_amplitude) || !std::isfinite(p.ring_amplitude) || !p.background_gradient.allFinite())
    throw ParameterError("render parameters cupping_amplitude, ring_amplitude, background_gradient must be finite");
}

Volume<float> render_coverage(const Scene& scene, const RenderParams& params, index_t z0, index_t n) {
  validate_render_params(params);
  check_range(scene, z0, n);
  const Prepared P = prepare(scene);
  const Shape& sh = scene.volume.shape;
  Volume<float> out = Volume<float>::uninitialized({n, sh.ny, sh.nx}, Spacing::isotropic(scene.volume.voxel_mm), {z0, 0, 0});
  if (out.size() > 0) coverage_box(P, {z0, 0, 0, n, sh.ny, sh.nx}, params.coverage_subsamples, out.data(), nullptr);
  return out;
}

Volume<float> render_wall_coverage(const Scene& scene, const RenderParams& params, index_t z0, index_t n) {
  validate_render_params(params);
  check_range(scene, z0, n);
  const Prepared P = prepare(scene);
  const Shape& sh = scene.volume.shape;
  Volume<float> out({n, sh.ny, sh.nx}, Spacing::isotropic(scene.volume.voxel_mm), {z0, 0, 0});
  FBuf fp(static_cast<std::size_t>(out.size()));
  if (out.size() > 0) coverage_box(P, {z0, 0, 0, n, sh.ny, sh.nx}, params.coverage_subsamples, fp.data(), out.data());
  return out;
}

Volume<float> render_slab_f32(const Scene& scene, const RenderParams& prm, index_t z0, index_t n) {
  validate_render_params(prm);
  check_range(scene, z0, n);
  const Prepared P = prepare(scene);
  const Shape& sh = scene.volume.shape;
  Volume<float> out = Volume<float>::uninitialized({n, sh.ny, sh.nx}, Spacing::isotropic(scene.volume.voxel_mm), {z0, 0, 0});
  if (out.size() == 0) return out;

  // 1–3: coverage (with the blur halo), levels, blur
  const int R = prm.blur_sigma_vox > 0 ? static_cast<int>(std::ceil(3.0 * prm.blur_sigma_vox)) : 0;
  const Box box{z0 - R, -R, -R, n + 2 * R, sh.ny + 2 * R, sh.nx + 2 * R};
  FBuf fp(static_cast<std::size_t>(box.size())), fw;
  if (P.walls.any()) fw = FBuf(fp.size());
  coverage_box(P, box, prm.coverage_subsamples, fp.data(), P.walls.any() ? fw.data() : nullptr);
  const float bg = static_cast<float>(prm.background_level);
  const float dp = static_cast<float>(prm.particle_level - prm.background_level);
  const float dw = static_cast<float>(prm.wall_level - prm.background_level);
  const index_t nb = box.size();
#pragma omp parallel for schedule(static)
  for (index_t q = 0; q < nb; ++q) {
    float v = bg + dp * fp[static_cast<std::size_t>(q)];
    if (!fw.empty()) v += dw * fw[static_cast<std::size_t>(q)];
    fp[static_cast<std::size_t>(q)] = v;
  }
  fw = {};
  if (R > 0)
    blur_crop(std::move(fp), box.nz, box.ny, box.nx, gauss_kernel(prm.blur_sigma_vox, R), R, out.data());
  else
    std::copy(fp.data(), fp.data() + fp.size(), out.data());
  fp = {};

  // 4–7: background, rings, noise (per voxel of the whole volume)
  const bool cup = prm.cupping_amplitude != 0, grad = !prm.background_gradient.isZero(), rings = prm.ring_amplitude != 0;
  const bool poisson = prm.photons_per_level > 0, gauss = prm.noise_sigma > 0;
  if (!(cup || grad || rings || poisson || gauss)) return out;
  Eigen::Vector3d axA((sh.nx - 1) * 0.5, (sh.ny - 1) * 0.5, 0.0), axU = Eigen::Vector3d::UnitZ();
  double rho_max = 0.5 * static_cast<double>(std::min(sh.nx, sh.ny));
  if (!scene.tubes.empty()) {
    axA = scene.volume.to_vox(scene.tubes[0].axis_point_mm);
    axU = scene.tubes[0].axis_dir.normalized();
    rho_max = scene.tubes[0].outer_radius_mm / scene.volume.voxel_mm;
  }
  if (prm.cupping_radius_vox > 0) rho_max = prm.cupping_radius_vox;
  const Eigen::Vector3d centre((sh.nx - 1) * 0.5, (sh.ny - 1) * 0.5, (sh.nz - 1) * 0.5);
#pragma omp parallel for collapse(2) schedule(static)
  for (index_t i = 0; i < n; ++i)
    for (index_t j = 0; j < sh.ny; ++j) {
      float* row = out.row(i, j);
      for (index_t k = 0; k < sh.nx; ++k) {
        const Eigen::Vector3d p(double(k), double(j), double(z0 + i));
        const std::uint64_t lin = static_cast<std::uint64_t>(((z0 + i) * sh.ny + j) * sh.nx + k);
        double v = row[k];
        double rho = 0;
        if (cup || rings) {
          const Eigen::Vector3d q = p - axA;
          rho = (q - q.dot(axU) * axU).norm();
        }
        if (cup) v += prm.cupping_amplitude * (rho / rho_max) * (rho / rho_max);
        if (grad) v += prm.background_gradient.dot(p - centre);
        if (rings) {
          const std::uint64_t m = static_cast<std::uint64_t>(std::floor(rho / prm.ring_width_vox));
          if (counter_uniform(prm.seed, kStreamRings, m, 0) < prm.ring_fraction)
            v += prm.ring_amplitude * (counter_uniform(prm.seed, kStreamRings, m, 1) < 0.5 ? -1.0 : 1.0);
        }
        if (poisson)
          v = static_cast<double>(counter_poisson(std::max(0.0, v) * prm.photons_per_level, prm.seed, kStreamPoisson, lin)) /
              prm.photons_per_level;
        if (gauss) v += prm.noise_sigma * counter_normal(prm.seed, kStreamGauss, lin, 0);
        row[k] = static_cast<float>(v);
      }
    }
  return out;
}

Volume<std::uint16_t> render_slab(const Scene& scene, const RenderParams& params, index_t z0, index_t n) {
  Volume<float> f = render_slab_f32(scene, params, z0, n);
  Volume<std::uint16_t> out = Volume<std::uint16_t>::uninitialized(f.shape(), f.spacing(), f.offset());
  const index_t N = f.size();
#pragma omp parallel for schedule(static)
  for (index_t q = 0; q < N; ++q) {
    const double v = std::nearbyint(static_cast<double>(f[q]));
    out[q] = static_cast<std::uint16_t>(std::clamp(v, 0.0, 65535.0));
  }
  return out;
}

Volume<std::uint32_t> render_labels(const Scene& scene, index_t z0, index_t n) {
  check_range(scene, z0, n);
  const Prepared P = prepare(scene);
  const Shape& sh = scene.volume.shape;
  Volume<std::uint32_t> out({n, sh.ny, sh.nx}, Spacing::isotropic(scene.volume.voxel_mm), {z0, 0, 0});
  std::vector<std::vector<int>> slice(static_cast<std::size_t>(n));
  for (std::size_t q = 0; q < P.prims.size(); ++q) {
    const Prim& pr = P.prims[q];
    for (index_t z = std::max(pr.z0, z0); z <= std::min(pr.z1, z0 + n - 1); ++z)
      slice[static_cast<std::size_t>(z - z0)].push_back(static_cast<int>(q));
  }
#pragma omp parallel
  {
    std::vector<double> best(static_cast<std::size_t>(sh.nx));
#pragma omp for collapse(2) schedule(dynamic, 4)
    for (index_t i = 0; i < n; ++i)
      for (index_t j = 0; j < sh.ny; ++j) {
        std::fill(best.begin(), best.end(), 0.0);
        std::uint32_t* row = out.row(i, j);
        for (int q : slice[static_cast<std::size_t>(i)]) {
          const Prim& pr = P.prims[static_cast<std::size_t>(q)];
          if (j < pr.y0 || j > pr.y1) continue;
          for (index_t k = std::max<index_t>(pr.x0, 0); k <= std::min(pr.x1, sh.nx - 1); ++k) {
            const double d = pr.sd(Eigen::Vector3d(double(k), double(j), double(z0 + i)));
            if (d < best[static_cast<std::size_t>(k)]) {  // strictly inside, and deeper than the previous owner
              best[static_cast<std::size_t>(k)] = d;
              row[k] = static_cast<std::uint32_t>(pr.particle + 1);
            }
          }
        }
      }
  }
  return out;
}

void render_volume(const Scene& scene, const RenderParams& params, index_t slab_slices,
                   const std::function<void(const Volume<std::uint16_t>&)>& sink) {
  if (slab_slices < 1) throw ParameterError(fmt::format("render slab_slices must be >= 1, found {}", slab_slices));
  const index_t nz = scene.volume.shape.nz;
  for (index_t z0 = 0; z0 < nz; z0 += slab_slices) sink(render_slab(scene, params, z0, std::min(slab_slices, nz - z0)));
}

Alone render_alone(const StarShape& shape, const Eigen::Matrix3d& R, const std::vector<ArmBend>& bends,
                   double voxel_mm, const Eigen::Vector3d& offset_vox, const RenderParams& params) {
  if (!(voxel_mm > 0) || !offset_vox.allFinite())
    throw ParameterError("render_alone: voxel_mm must be > 0 and offset_vox finite");
  Alone a;
  a.scene.shapes = {shape};
  const index_t n = index_t(std::ceil(bounding_radius_mm(shape) * 2 / voxel_mm)) + 10;
  a.scene.volume.shape = {n, n, n};
  a.scene.volume.voxel_mm = voxel_mm;
  SceneParticle p;
  p.R = R;
  p.bends = bends;
  p.centre_mm = (Eigen::Vector3d::Constant(0.5 * double(n - 1)) + offset_vox) * voxel_mm;
  a.scene.particles = {p};
  a.centre_vox = a.scene.volume.to_vox(p.centre_mm);
  a.grey = render_slab(a.scene, params, 0, n);
  return a;
}

}  // namespace ct::synth
