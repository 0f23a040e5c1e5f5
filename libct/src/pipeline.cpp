#include "ct/pipeline.hpp"

#include <cmath>

#include <fmt/core.h>

#include "ct/particle.hpp"

namespace ct {

std::string_view threshold_mode_name(ThresholdMode m) {
  switch (m) {
    case ThresholdMode::otsu_global: return "otsu";
    case ThresholdMode::otsu_per_slice: return "otsu-per-slice";
    case ThresholdMode::manual: return "manual";
  }
  return "?";
}

ThresholdMode parse_threshold_mode(std::string_view s) {
  if (s == "otsu") return ThresholdMode::otsu_global;
  if (s == "otsu-per-slice") return ThresholdMode::otsu_per_slice;
  if (s == "manual") return ThresholdMode::manual;
  throw ParameterError(fmt::format("unknown threshold mode '{}' (expected otsu, otsu-per-slice or manual)", s));
}

void SegmentParams::validate() const {
  auto bad = [](const std::string& m) { throw ParameterError(m); };
  if (!(std::isfinite(d_mm) && d_mm > 0)) bad(fmt::format("d_mm = {} must be a finite length > 0", d_mm));
  if (!(std::isfinite(L_mm) && L_mm >= d_mm)) bad(fmt::format("L_mm = {} must be finite and ≥ d_mm = {}", L_mm, d_mm));
  if (!(erosion_fraction >= 0 && erosion_fraction < 0.5))
    bad(fmt::format("erosion_fraction = {} must be in [0, 0.5) of the arm diameter", erosion_fraction));
  if (erosion_radius_vox && !(std::isfinite(*erosion_radius_vox) && *erosion_radius_vox >= 0))
    bad(fmt::format("erosion_radius_vox = {} must be finite and ≥ 0", *erosion_radius_vox));
  if (!(min_component_fraction >= 0 && min_component_fraction <= 1))
    bad(fmt::format("min_component_fraction = {} must be in [0, 1]", min_component_fraction));
  if (min_component_voxels && *min_component_voxels < 0)
    bad(fmt::format("min_component_voxels = {} must be ≥ 0", *min_component_voxels));
  if (slab_slices < 1) bad(fmt::format("slab_slices = {} must be ≥ 1", slab_slices));
}

double expected_core_voxels(const SegmentParams& p, const Spacing& sp) {
  // The eroded particle is (to first order) the particle with its surface moved in by r: d' = d − 2r, L' = L − 2r.
  const double r_mm = p.erosion_fraction * p.d_mm;
  const double d = p.d_mm - 2 * r_mm, L = p.L_mm - 2 * r_mm;
  const bool sphere = p.L_mm <= p.d_mm;
  const double v_mm3 = sphere ? volume_mm3(StarShape::sphere(d)) : volume_mm3(StarShape::hexapod(d, L));
  return v_mm3 / (sp.x_mm * sp.y_mm * sp.z_mm);
}

namespace {

index_t count_foreground(VolumeView<const std::uint8_t> m) {
  index_t n = 0;
#pragma omp parallel for reduction(+ : n) schedule(static)
  for (index_t r = 0; r < m.nz() * m.ny(); ++r) {
    const std::uint8_t* row = m.row(r / m.ny(), r % m.ny());
    for (index_t k = 0; k < m.nx(); ++k) n += row[k];
  }
  return n;
}

}  // namespace

Segmentation segment(io::SlabReader& reader, const SegmentParams& p, RunReport& report) {
  p.validate();
  Segmentation out;
  out.input = reader.info();
  const io::VolumeInfo& info = out.input;
  if (info.dtype != DType::u16 && info.dtype != DType::u8)
    throw InputError(fmt::format("'{}' holds {} voxels; segmentation takes 8- or 16-bit integer CT data", info.source,
                                 dtype_name(info.dtype)));
  if (!info.spacing_known && !p.erosion_radius_vox)
    throw ParameterError(fmt::format(
        "the voxel size of '{}' is unknown: give it (e.g. --voxel-mm) or an erosion radius in voxels", info.source));
  const Shape shape = info.shape;
  const index_t slab = std::min<index_t>(p.slab_slices, std::max<index_t>(shape.nz, 1));

  // Threshold: pass 1 over the data unless manual.
  if (p.threshold_mode == ThresholdMode::manual) {
    out.threshold = p.manual_threshold;
    report.skip("histogram", fmt::format("manual threshold t = {}", p.manual_threshold));
  } else {
    report.run("histogram", [&] {
      Histogram h;
      std::vector<OtsuResult> slices;
      for (index_t z0 = 0; z0 < shape.nz; z0 += slab) {
        const auto v = io::read_slab_u16(reader, z0, std::min(slab, shape.nz - z0));
        h.add(histogram(v.view()));
        if (p.threshold_mode == ThresholdMode::otsu_per_slice) {
          auto s = otsu_slices(v.view());
          slices.insert(slices.end(), s.begin(), s.end());
        }
      }
      if (h.counts.empty()) h.counts.assign(65536, 0);
      const OtsuResult g = otsu(h);
      out.threshold = static_cast<std::uint16_t>(g.threshold);
      if (p.threshold_mode == ThresholdMode::otsu_per_slice)
        out.slice_thresholds = resolve_slice_thresholds(slices, out.threshold, p.per_slice);
      index_t fallback = 0;
      for (std::size_t i = 0; i < out.slice_thresholds.size(); ++i)
        fallback += (slices[i].effectiveness < p.per_slice.min_effectiveness || slices[i].effectiveness <= 0);
      report.note("histogram",
                  p.threshold_mode == ThresholdMode::otsu_per_slice
                      ? fmt::format("Otsu per slice, global t = {} (η = {:.3f}), {} weak slices use it", out.threshold,
                                    g.effectiveness, fallback)
                      : fmt::format("Otsu t = {} (η = {:.3f})", out.threshold, g.effectiveness));
    });
  }

  // Erosion radius.
  if (p.erosion_radius_vox) {
    out.erosion_radius = Radius::vox(*p.erosion_radius_vox);
    out.erosion_radius_mm = *p.erosion_radius_vox * info.spacing.x_mm;
  } else {
    out.erosion_radius_mm = p.erosion_fraction * p.d_mm;
    out.erosion_radius = Radius::mm(out.erosion_radius_mm);
  }

  // Pass 2: binarize and erode slab by slab.
  out.core.emplace(Mask::uninitialized(shape, info.spacing));
  report.run("binarize+erode", [&] {
    Eroder er(shape, out.erosion_radius, info.spacing);
    Mask bin;
    auto store = [&](const Mask& eroded) {
      for (index_t i = 0; i < eroded.nz(); ++i)
        std::copy_n(eroded.row(i, 0), shape.ny * shape.nx, out.core->row(eroded.offset().z + i, 0));
    };
    for (index_t z0 = 0; z0 < shape.nz; z0 += slab) {
      const index_t n = std::min(slab, shape.nz - z0);
      const auto v = io::read_slab_u16(reader, z0, n);
      if (bin.nz() != n) bin = Mask::uninitialized(v.shape(), info.spacing);
      if (p.threshold_mode == ThresholdMode::otsu_per_slice) {
        std::vector<std::uint16_t> t(out.slice_thresholds.begin() + z0, out.slice_thresholds.begin() + z0 + n);
        bin = binarize_per_slice(v.view(), t);
      } else {
        binarize_into(v.view(), out.threshold, bin.view());
      }
      out.foreground_voxels += count_foreground(bin.view());
      store(er.push(bin.view()));
    }
    store(er.finish());
    out.core_voxels = count_foreground(out.core->view());
    report.note("binarize+erode",
                fmt::format("r = {:.4g} mm (reaches {} slices); {} foreground → {} core voxels",
                            out.erosion_radius_mm, er.reach(), out.foreground_voxels, out.core_voxels));
  });

  report.run("label", [&] {
    out.components = label_runs(out.core->view(), p.connectivity);
    const index_t before = out.components.n_components;
    out.min_component_voxels =
        p.min_component_voxels ? *p.min_component_voxels
                               : static_cast<index_t>(std::floor(p.min_component_fraction *
                                                                 expected_core_voxels(p, info.spacing)));
    if (out.min_component_voxels > 0) out.components = remove_small_components(out.components, out.min_component_voxels);
    out.specks_removed = before - out.components.n_components;
    report.note("label", fmt::format("{} components ({}-connected), {} specks < {} voxels dropped",
                                     out.components.n_components, static_cast<int>(p.connectivity),
                                     out.specks_removed, out.min_component_voxels));
  });
  if (!p.keep_core) out.core.reset();
  return out;
}

}  // namespace ct
