#include "ct/pipeline.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <fmt/core.h>

#include "ct/crops.hpp"
#include "ct/denoise.hpp"
#include "ct/edge_profile.hpp"
#include "ct/io/memory_reader.hpp"
#include "ct/particle.hpp"
#include "ct/pose.hpp"
#include "ct/junction_seeds.hpp"
#include "ct/missed_spheres.hpp"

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

std::string_view detect_mode_name(DetectMode m) {
  switch (m) {
    case DetectMode::none: return "none";
    case DetectMode::auto_detect: return "auto";
    case DetectMode::required: return "required";
  }
  return "?";
}

DetectMode parse_detect_mode(std::string_view s, std::string_view what) {
  if (s == "none") return DetectMode::none;
  if (s == "auto") return DetectMode::auto_detect;
  if (s == "required") return DetectMode::required;
  throw ParameterError(fmt::format("unknown {} mode '{}' (expected none, auto or required)", what, s));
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
  if (!(std::isfinite(tube_margin_vox) && tube_margin_vox >= 0))
    bad(fmt::format("tube_margin_vox = {} must be finite and ≥ 0", tube_margin_vox));
  tube_options.validate();
  if (!(std::isfinite(floor_margin_vox) && floor_margin_vox >= 0))
    bad(fmt::format("floor_margin_vox = {} must be finite and ≥ 0", floor_margin_vox));
  floor_options.validate();
  if (slab_slices < 1) bad(fmt::format("slab_slices = {} must be ≥ 1", slab_slices));
  if (!(min_cnr >= 0 && std::isfinite(min_cnr))) bad(fmt::format("min_cnr = {} must be finite and ≥ 0", min_cnr));
  if (!(denoise_below_cnr >= 0)) bad(fmt::format("denoise_below_cnr = {} must be ≥ 0", denoise_below_cnr));
  if (!(std::isfinite(denoise_sigma_vox) && denoise_sigma_vox > 0 && denoise_sigma_vox <= 5))
    bad(fmt::format("denoise_sigma_vox = {} must be in (0, 5]", denoise_sigma_vox));
}

std::uint64_t streamed_working_set_bytes(const io::VolumeInfo& info) {
  // The streamed run's peak (bench/RESULTS.md, 1500³ α = 10: 3.53 GiB = 1.12 byte per voxel): the eroded core mask
  // (1 byte per voxel) and, above it, slabs, the eroder's window, the component runs and the crops' windows.
  return static_cast<std::uint64_t>(1.2 * static_cast<double>(info.shape.size())) + (std::uint64_t{512} << 20);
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

// "976.6 KiB (1000000 B)": binary units with the exact count, so that a budget and a size are never both "0.00".
std::string format_bytes(std::uint64_t b) {
  static const char* const unit[] = {"B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"};
  double v = static_cast<double>(b);
  int u = 0;
  while (v >= 1024 && u < 6) v /= 1024, ++u;
  return u == 0 ? fmt::format("{} B", b) : fmt::format("{:.1f} {} ({} B)", v, unit[u], b);
}

index_t count_foreground(VolumeView<const std::uint8_t> m) {
  index_t n = 0;
#pragma omp parallel for reduction(+ : n) schedule(static)
  for (index_t r = 0; r < m.nz() * m.ny(); ++r) {
    const std::uint8_t* row = m.row(r / m.ny(), r % m.ny());
    for (index_t k = 0; k < m.nx(); ++k) n += row[k];
  }
  return n;
}

// The scan read once into memory when it fits the budget (SegmentParams::memory_limit_bytes), else nothing: the
// stages then stream from the file, one read each. The report says which, and why.
std::unique_ptr<io::MemoryReader> hold_in_memory_if_it_fits(io::SlabReader& reader, const SegmentParams& p,
                                                            RunReport& report) {
  if (dynamic_cast<io::MemoryReader*>(&reader) != nullptr) {
    report.skip("read into memory", "the scan is in memory already");
    return nullptr;
  }
  const io::VolumeInfo& info = reader.info();
  if (!p.memory_limit_bytes) {
    report.skip("read into memory", "streamed (each stage reads the file; the page cache keeps what fits): no "
                                    "memory limit given");
    return nullptr;
  }
  const std::uint64_t scan = io::checked_volume_bytes(info.shape, info.dtype, info.source);
  const std::uint64_t streamed = streamed_working_set_bytes(info);
  const std::uint64_t limit = *p.memory_limit_bytes;
  const std::string budget = "the memory limit " + format_bytes(limit);
  if (streamed > limit || scan > limit - streamed) {
    report.skip("read into memory",
                fmt::format("streamed (each stage reads the file): the scan {} and the streamed run's working set {} "
                            "exceed {}", format_bytes(scan), format_bytes(streamed), budget));
    return nullptr;
  }
  return report.run("read into memory", [&] {
    auto held = io::MemoryReader::read_whole(reader);
    report.note("read into memory", fmt::format("the scan ({}) read once; every stage runs on that copy: it and the "
                                                "streamed run's working set {} fit {}",
                                                format_bytes(scan), format_bytes(streamed), budget));
    return held;
  });
}

// The report counts what `reader` (the scan's file, or the caller's reader) delivers per stage while it lives.
class ReadCounterScope {
 public:
  ReadCounterScope(RunReport& report, const io::SlabReader& reader) : report_(report) {
    report_.set_read_counter([&reader] { return double(reader.bytes_read()); });
  }
  ~ReadCounterScope() { report_.set_read_counter(nullptr); }
  ReadCounterScope(const ReadCounterScope&) = delete;
  ReadCounterScope& operator=(const ReadCounterScope&) = delete;

 private:
  RunReport& report_;
};

// What the segmentation refuses, checked before anything is read (or held).
void check_segment_input(const io::VolumeInfo& info, const SegmentParams& p) {
  if (info.dtype != DType::u16 && info.dtype != DType::u8)
    throw InputError(fmt::format("'{}' holds {} voxels; segmentation takes 8- or 16-bit integer CT data", info.source,
                                 dtype_name(info.dtype)));
  if (!info.spacing_known && !p.erosion_radius_vox)
    throw ParameterError(fmt::format(
        "the voxel size of '{}' is unknown: give it (e.g. --voxel-mm) or an erosion radius in voxels", info.source));
}

Segmentation segment_scan(io::SlabReader& reader, const SegmentParams& p, RunReport& report) {
  Segmentation out;
  out.input = reader.info();
  const io::VolumeInfo& info = out.input;  // checked by segment() / analyze() (check_segment_input)
  const Shape shape = info.shape;
  const index_t slab = std::min<index_t>(p.slab_slices, std::max<index_t>(shape.nz, 1));

  // Threshold: pass 1 over the data unless manual (again over the smoothed scan when it is denoised).
  auto histogram_pass = [&](io::SlabReader& r, const std::string& stage) {
    Histogram h;
    report.run(stage, [&] {
      std::vector<OtsuResult> slices;
      io::SlabBufferU16 buffer;
      for (index_t z0 = 0; z0 < shape.nz; z0 += slab) {
        const auto v = buffer.read(r, z0, std::min(slab, shape.nz - z0));
        h.add(histogram(v));
        if (p.threshold_mode == ThresholdMode::otsu_per_slice) {
          auto sl = otsu_slices(v);
          slices.insert(slices.end(), sl.begin(), sl.end());
        }
      }
      if (h.counts.empty()) h.counts.assign(65536, 0);
      const OtsuResult g = otsu(h);
      out.threshold = static_cast<std::uint16_t>(g.threshold);
      // the three-class Otsu's lower threshold, kept when its middle class (a container less dense than the
      // particles) holds at least 2 % of the voxels; else the global one (no retry of the tube search)
      const Otsu3Result g3 = otsu3(h);
      std::int64_t middle = 0;
      for (std::int64_t v = g3.t1 + 1; v <= g3.t2 && v < std::int64_t(h.counts.size()); ++v) middle += h.counts[std::size_t(v)];
      out.lower_threshold = double(middle) >= 0.02 * double(std::max<std::int64_t>(h.total(), 1))
                                ? static_cast<std::uint16_t>(std::clamp<std::int64_t>(g3.t1, 0, out.threshold))
                                : out.threshold;
      if (p.threshold_mode == ThresholdMode::otsu_per_slice)
        out.slice_thresholds = resolve_slice_thresholds(slices, out.threshold, p.per_slice);
      index_t fallback = 0;
      for (std::size_t i = 0; i < out.slice_thresholds.size(); ++i)
        fallback += (slices[i].effectiveness < p.per_slice.min_effectiveness || slices[i].effectiveness <= 0);
      report.note(stage, p.threshold_mode == ThresholdMode::otsu_per_slice
                             ? fmt::format("Otsu per slice, global t = {} (η = {:.3f}), {} weak slices use it",
                                           out.threshold, g.effectiveness, fallback)
                             : fmt::format("Otsu t = {} (η = {:.3f})", out.threshold, g.effectiveness));
    });
    return h;
  };
  std::optional<GaussianSmoothedReader> smoothed;
  if (p.threshold_mode == ThresholdMode::manual) {
    out.threshold = out.lower_threshold = p.manual_threshold;
    report.skip("histogram", fmt::format("manual threshold t = {}", p.manual_threshold));
    report.skip("noise", "manual threshold: no histogram");
    report.skip("denoise", "manual threshold");
  } else {
    const Histogram h = histogram_pass(reader, "histogram");
    report.run("noise", [&] {
      out.noise = estimate_noise(h, out.threshold);
      measure_noise_correlation(reader, out.noise);
      const NoiseEstimate& e = out.noise;
      report.note("noise", fmt::format("air {:.0f} ± {:.1f}, material above it {:.0f} ({:.3g} % of the voxels beyond "
                                       "4σ), CNR {:.2f}; adjacent air voxels correlate by {:.3f} (Gaussian σ {:.2f} "
                                       "voxel)",
                                       e.air_level, e.air_sigma, e.material_level, 100 * e.excess_fraction, e.cnr,
                                       e.lag1_correlation, e.correlation_sigma_vox));
    });
    // refused only when even the brightest material lies within min_cnr σ of the air (a light, bulky container can
    // hold the mode above t: its CNR is not the particles')
    if (!out.noise.material() || out.noise.cnr_high < p.min_cnr)
      out.not_measured = out.noise.material()
                             ? fmt::format("CNR {:.2f} < {}: too little contrast above the noise to measure anything",
                                           out.noise.cnr_high, p.min_cnr)
                             : std::string("nothing above the air's noise (pure noise, empty or constant scan)");
    if (out.not_measured.empty() && (out.noise.cnr < p.denoise_below_cnr || std::isinf(p.denoise_below_cnr))) {
      smoothed.emplace(reader, p.denoise_sigma_vox);
      out.denoised = true;
      histogram_pass(*smoothed, "denoise");
      report.note("denoise", fmt::format("{}: the segmentation runs on the scan smoothed by a Gaussian of σ = {} "
                                         "voxel (the fits keep the raw grey); {}",
                                         std::isinf(p.denoise_below_cnr)
                                             ? fmt::format("CNR {:.2f}, smoothing asked for at any CNR", out.noise.cnr)
                                             : fmt::format("CNR {:.2f} < {}", out.noise.cnr, p.denoise_below_cnr),
                                         p.denoise_sigma_vox, report.stages().back().note));
    } else {
      report.skip("denoise", out.not_measured.empty()
                                 ? fmt::format("CNR {:.2f} ≥ {}", out.noise.cnr, p.denoise_below_cnr)
                                 : out.not_measured);
    }
  }
  // Erosion radius.
  if (p.erosion_radius_vox) {
    out.erosion_radius = Radius::vox(*p.erosion_radius_vox);
    out.erosion_radius_mm = *p.erosion_radius_vox * info.spacing.x_mm;
  } else {
    out.erosion_radius_mm = p.erosion_fraction * p.d_mm;
    out.erosion_radius = Radius::mm(out.erosion_radius_mm);
  }

  io::SlabReader& src = smoothed ? static_cast<io::SlabReader&>(*smoothed) : reader;
  if (!out.not_measured.empty()) {  // a scan of noise: an empty result, every stage skipped saying why
    for (const char* st : {"tube", "floor", "bore threshold", "binarize+erode", "label"})
      report.skip(st, out.not_measured);
    Mask none(shape, info.spacing);
    out.components = label_runs(none.view(), p.connectivity);
    if (p.keep_core) out.core.emplace(std::move(none));
    return out;
  }

  // Tube: found from a sample of slices at the threshold.
  if (p.tube == TubeMode::none) {
    report.skip("tube", "tube mode none");
  } else {
    report.run("tube", [&] {
      out.tube = find_tube(src, out.threshold, p.tube_options);
      // a tube less dense than the particles can lie below the global threshold: looked for again at the lower
      // threshold of the three-class Otsu (air | container | particles)
      bool lower = false;
      if (!out.tube && out.lower_threshold < out.threshold) {
        out.tube = find_tube(src, out.lower_threshold, p.tube_options);
        lower = out.tube.has_value();
      }
      if (!out.tube && p.tube == TubeMode::required)
        throw InputError(fmt::format("'{}': no tube found (tube mode required; {} slices sampled)", info.source,
                                     std::min(p.tube_options.sample_slices, shape.nz)));
      report.note("tube", out.tube ? fmt::format("axis through ({:.2f}, {:.2f}, {:.2f}) vox along ({:.4f}, {:.4f}, "
                                                 "{:.4f}), r_in {:.2f} vox, r_out {:.2f} vox, rms {:.3f} vox, "
                                                 "{} ring slices{}",
                                                 out.tube->axis_point_vox.x(), out.tube->axis_point_vox.y(),
                                                 out.tube->axis_point_vox.z(), out.tube->axis_dir.x(),
                                                 out.tube->axis_dir.y(), out.tube->axis_dir.z(),
                                                 out.tube->inner_radius_vox, out.tube->outer_radius_vox,
                                                 out.tube->rms_residual_vox, out.tube->slices_used,
                                                 out.tube->edge_sigma_vox > 0
                                                     ? fmt::format(", radii from the wall profile (edge σ {:.2f} vox)",
                                                                   out.tube->edge_sigma_vox)
                                                     : std::string(", radii from the edge crossings")) +
                                         (lower ? fmt::format(", found at the three-class Otsu's lower t = {}",
                                                              out.lower_threshold)
                                                : std::string()) +
                                         (out.tube->ray_average > 0
                                              ? fmt::format(", each ray averaged with {} on either side (noisy "
                                                            "crossings)",
                                                            out.tube->ray_average)
                                              : std::string()) +
                                         (out.tube->upper
                                              ? fmt::format("; split cell: above z = {:.1f} vox the axis through "
                                                            "({:.2f}, {:.2f}, {:.2f})",
                                                            out.tube->split_z_vox, out.tube->upper->axis_point_vox.x(),
                                                            out.tube->upper->axis_point_vox.y(),
                                                            out.tube->upper->axis_point_vox.z())
                                              : std::string())
                                   : std::string("no tube found: nothing masked"));
    });
  }

  // Floor: found from the bottom slices (inside the tube's bore when there is one).
  if (p.floor == FloorMode::none) {
    report.skip("floor", "floor mode none");
  } else {
    report.run("floor", [&] {
      // A floor of the tube's material may lie below the particles' threshold (a container less dense than the
      // particles): with a tube its slices are judged against the midpoint of the tube's wall and background levels.
      const std::uint16_t t_floor = floor_threshold(out.threshold, out.tube ? &*out.tube : nullptr);
      out.floor = find_floor(src, t_floor, out.tube ? &*out.tube : nullptr, p.floor_options);
      if (!out.floor && p.floor == FloorMode::required)
        throw InputError(fmt::format("'{}': no floor found (floor mode required: no slab filling the {} in the "
                                     "bottom slices)",
                                     info.source, out.tube ? "tube's bore" : "slice"));
      report.note("floor", out.floor ? fmt::format("top surface z = {:.3f} vox (slab slices {}..{}, grey {:.0f} "
                                                   "under {:.0f} above, {} slices read)",
                                                   out.floor->z_vox, out.floor->bottom_slice, out.floor->top_slice,
                                                   out.floor->floor_level, out.floor->background_level,
                                                   out.floor->slices_read)
                                     : std::string("no floor found: nothing masked"));
    });
  }

  // The particles' threshold from the bore: a container lighter than the particles pulls the global Otsu split
  // towards the air (their blurred necks then merge); the bore's own histogram (air and particles only) does not
  // depend on the container. The higher of the two is kept, so a denser container changes nothing.
  if (p.threshold_mode == ThresholdMode::otsu_global && out.tube) {
    report.run("bore threshold", [&] {
      const double z_min = out.floor ? out.floor->z_vox + p.floor_margin_vox : -1.0;
      const OtsuResult b = otsu(bore_histogram(src, *out.tube, p.tube_margin_vox, z_min));
      const auto tb = static_cast<std::uint16_t>(std::clamp<std::int64_t>(b.threshold, 0, 65535));
      const bool raise = b.effectiveness > 0 && tb > out.threshold;
      report.note("bore threshold", fmt::format("Otsu of the tube's bore t = {} (η = {:.3f}): {}", tb, b.effectiveness,
                                                raise ? fmt::format("raises the global t = {}", out.threshold)
                                                      : fmt::format("the global t = {} kept", out.threshold)));
      if (raise) out.threshold = tb;
    });
  } else {
    report.skip("bore threshold", out.tube ? "not global Otsu" : "no tube");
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
    io::SlabBufferU16 buffer;
    for (index_t z0 = 0; z0 < shape.nz; z0 += slab) {
      const index_t n = std::min(slab, shape.nz - z0);
      const auto v = buffer.read(src, z0, n);
      if (bin.nz() != n) bin = Mask::uninitialized(v.shape(), info.spacing);
      if (p.threshold_mode == ThresholdMode::otsu_per_slice) {
        std::vector<std::uint16_t> t(out.slice_thresholds.begin() + z0, out.slice_thresholds.begin() + z0 + n);
        bin = binarize_per_slice(v, t);
      } else {
        binarize_into(v, out.threshold, bin.view());
      }
      if (out.tube) mask_tube(*out.tube, p.tube_margin_vox, bin.view(), z0);
      if (out.floor) mask_floor(*out.floor, p.floor_margin_vox, bin.view(), z0);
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
    index_t all_voxels = 0, kept_voxels = 0;
    for (const ComponentStats& c : out.components.stats) all_voxels += c.voxels;
    if (out.min_component_voxels > 0) out.components = remove_small_components(out.components, out.min_component_voxels);
    for (const ComponentStats& c : out.components.stats) kept_voxels += c.voxels;
    out.specks_removed = before - out.components.n_components;
    out.speck_voxels = all_voxels - kept_voxels;
    report.note("label", fmt::format("{} components ({}-connected), {} specks < {} voxels dropped ({:.2f} % of the "
                                     "core voxels)",
                                     out.components.n_components, static_cast<int>(p.connectivity),
                                     out.specks_removed, out.min_component_voxels, 100.0 * speck_fraction(out)));
  });
  if (!p.keep_core) out.core.reset();
  return out;
}

}  // namespace

Segmentation segment(io::SlabReader& reader, const SegmentParams& p, RunReport& report) {
  p.validate();
  check_segment_input(reader.info(), p);
  const ReadCounterScope counted(report, reader);
  const auto held = hold_in_memory_if_it_fits(reader, p, report);
  return segment_scan(held ? *held : reader, p, report);
}

}  // namespace ct

// ------------------------------------------------------------------------------------------------ analyze

namespace ct {

std::string_view arm_points_name(ArmPoints a) {
  switch (a) {
    case ArmPoints::cylinder: return "cylinder";
    case ArmPoints::grey: return "grey";
    case ArmPoints::core: return "core";
    case ArmPoints::skeleton: return "skeleton";
  }
  return "?";
}

ArmPoints parse_arm_points(std::string_view s) {
  if (s == "cylinder") return ArmPoints::cylinder;
  if (s == "grey") return ArmPoints::grey;
  if (s == "core") return ArmPoints::core;
  if (s == "skeleton") return ArmPoints::skeleton;
  throw ParameterError(fmt::format("unknown arm points '{}' (expected cylinder, grey, core or skeleton)", s));
}

std::string_view particle_size_name(ParticleSize s) {
  switch (s) {
    case ParticleSize::nominal: return "nominal";
    case ParticleSize::fitted: return "fitted";
    case ParticleSize::automatic: return "auto";
  }
  return "?";
}

ParticleSize parse_particle_size(std::string_view s) {
  if (s == "nominal") return ParticleSize::nominal;
  if (s == "fitted") return ParticleSize::fitted;
  if (s == "auto") return ParticleSize::automatic;
  throw ParameterError(fmt::format("unknown particle size '{}' (expected nominal, fitted or auto)", s));
}

void AnalyzeParams::validate() const {
  contact.validate();
  if (!(contact_fraction > 0 && contact_fraction < 1))
    throw ParameterError(fmt::format("contact fraction {} must lie in (0, 1)", contact_fraction));
  segment.validate();
  if (!(std::isfinite(multi_volume_ratio) && multi_volume_ratio > 1))
    throw ParameterError(fmt::format("multi_volume_ratio = {} must be > 1", multi_volume_ratio));
  if (!(polydisperse_erosion_fraction >= 0 && polydisperse_erosion_fraction < 0.5))
    throw ParameterError(fmt::format("polydisperse erosion fraction {} must lie in [0, 0.5) (0: never)",
                                     polydisperse_erosion_fraction));
  if (!(fragmented_core_fraction >= 0 && fragmented_core_fraction <= 1))
    throw ParameterError(fmt::format("fragmented_core_fraction = {} must lie in [0, 1] (0: never)",
                                     fragmented_core_fraction));
  if (!(polydisperse_p10_ratio > 0 && polydisperse_p10_ratio <= 1))
    throw ParameterError(fmt::format("polydisperse_p10_ratio = {} must lie in (0, 1]", polydisperse_p10_ratio));
  if (!(size_spread_ratio > 0 && size_spread_ratio <= 1))
    throw ParameterError(fmt::format("size_spread_ratio = {} must lie in (0, 1]", size_spread_ratio));
  if (sphere_passes < 0 || sphere_passes > 10)
    throw ParameterError(fmt::format("sphere passes {} must lie in 0..10", sphere_passes));
  match.validate();
  arms.validate();
  analysis.validate();
}

StarShape ParticleResult::shape(const StarShape& nominal) const {
  if (!own_size) return nominal;
  StarShape s = nominal;
  s.d_mm = size.d_mm;
  s.L_mm = size.L_mm;
  return s;
}

bool ParticleResult::failed() const {
  for (std::size_t b = 0; b <= flags.size();) {
    const std::size_t e = std::min(flags.find('|', b), flags.size());
    if (std::string_view(flags).substr(b, e - b) == "failed") return true;
    b = e + 1;
  }
  return false;
}

namespace {

void add_flag(std::string& flags, std::string_view f) {
  if (f.empty()) return;
  if (!flags.empty()) flags += '|';
  flags += f;
}

// The flags without every token equal to f.
void remove_flag(std::string& flags, std::string_view f) {
  std::string out;
  for (std::size_t b = 0; b <= flags.size();) {
    const std::size_t e = std::min(flags.find('|', b), flags.size());
    const std::string_view t = std::string_view(flags).substr(b, e - b);
    if (t != f) add_flag(out, t);
    b = e + 1;
  }
  flags = std::move(out);
}

// A hexapod's skeleton is computed when the outputs keep it or the arm lines are fitted through it.
bool needs_skeleton(const AnalyzeParams& p) { return p.skeletons || (p.bends && p.arm_points == ArmPoints::skeleton); }

// Everything one particle needs from its crop, and what it gives back.
struct ParticleJob {
  const Candidate* candidate = nullptr;
  ParticleResult result;
};

// A split piece's core placed into the crop's box.
Mask piece_on_crop(const ParticleCrop& crop, const Mask& piece) {
  Mask m(crop.own.shape(), crop.own.spacing(), crop.own.offset());
  const Offset lo = crop.own.offset(), plo = piece.offset();
  for (index_t i = 0; i < piece.nz(); ++i)
    for (index_t j = 0; j < piece.ny(); ++j)
      for (index_t k = 0; k < piece.nx(); ++k)
        if (piece.view()(i, j, k)) m.view()(plo.z - lo.z + i, plo.y - lo.y + j, plo.x - lo.x + k) = 1;
  return m;
}

// The tube wall and what lies beyond it (radial distance ≥ inner − margin, as mask_tube drops it) marked in a
// crop's foreign mask, so that the bright wall does not pull a fit. The bore is convex: a box whose eight corners
// are inside needs no per-voxel test.
void mark_tube(const TubeFit& tube, double margin_vox, VolumeView<std::uint8_t> foreign) {
  const Offset lo = foreign.offset();
  const double limit = tube.inner_radius_vox - margin_vox;
  bool all_inside = true;
  for (int c = 0; c < 8 && all_inside; ++c) {
    const Eigen::Vector3d q(double(lo.x + (c & 1 ? foreign.nx() - 1 : 0)), double(lo.y + (c & 2 ? foreign.ny() - 1 : 0)),
                            double(lo.z + (c & 4 ? foreign.nz() - 1 : 0)));
    all_inside = tube_radial_distance_vox(tube, q) < limit - 1.0;
  }
  if (all_inside) return;
  for (index_t i = 0; i < foreign.nz(); ++i)
    for (index_t j = 0; j < foreign.ny(); ++j)
      for (index_t k = 0; k < foreign.nx(); ++k)
        if (tube_radial_distance_vox(tube, Eigen::Vector3d(double(lo.x + k), double(lo.y + j), double(lo.z + i))) >=
            limit)
          foreign(i, j, k) = 1;
}

// The floor slab and the band above it (z ≤ z_floor + margin, as mask_floor drops it) marked in a crop's foreign
// mask, like the tube wall.
void mark_floor(const FloorFit& floor, double margin_vox, VolumeView<std::uint8_t> foreign) {
  const Offset lo = foreign.offset();
  for (index_t i = 0; i < foreign.nz() && double(lo.z + i) <= floor.z_vox + margin_vox; ++i)
    for (index_t j = 0; j < foreign.ny(); ++j) std::fill_n(foreign.row(i, j), foreign.nx(), std::uint8_t{1});
}

// The container's parts (tube wall, floor) marked in a foreign mask, each with its margin + `extra_vox`.
void mark_container(const Segmentation& seg, const SegmentParams& p, double extra_vox, VolumeView<std::uint8_t> m) {
  if (seg.tube) mark_tube(*seg.tube, p.tube_margin_vox + extra_vox, m);
  if (seg.floor) mark_floor(*seg.floor, p.floor_margin_vox + extra_vox, m);
}

// The fits' options with the scan's measured noise σ (the overlaps' expected value; 0 — the fits' own rms — without a
// measurement, e.g. with a manual threshold).
MatchOptions scan_match_options(const AnalyzeParams& p, const Segmentation& seg) {
  MatchOptions m = p.match;
  m.noise_sigma = std::isfinite(seg.noise.air_sigma) && seg.noise.air_sigma > 0 ? seg.noise.air_sigma : 0.0;
  return m;
}

// The masks a particle is measured with: its own core (a split piece gets its own) and the foreign mask — the
// neighbours' cores dilated by reach_vox (as cut with the crop), the other pieces of a split component, the tube
// wall. Copies where the crop's masks are shared by several pieces or must change.
struct CropMasks {
  std::optional<Mask> own_piece, foreign_copy;
  MaskView own;
  VolumeView<std::uint8_t> foreign;
};
void crop_masks(ParticleCrop& crop, const Candidate& cand, bool crop_shared, const Segmentation& seg,
                const SegmentParams& sp_params, index_t reach_vox, double extra_margin_vox, CropMasks& m) {
  const Spacing sp = crop.grey.spacing();
  const Offset lo = crop.grey.offset();
  if (cand.mask) m.own_piece = piece_on_crop(crop, *cand.mask);
  m.own = m.own_piece ? m.own_piece->view() : MaskView(crop.own);
  if (cand.mask || ((seg.tube || seg.floor) && crop_shared)) m.foreign_copy = Mask::copy_of(crop.foreign);
  m.foreign = m.foreign_copy ? m.foreign_copy->view() : crop.foreign;
  if (cand.mask) {  // the other pieces of the same component are neighbours too
    Mask others(m.own.shape(), sp, lo);
    for (index_t i = 0; i < m.own.size(); ++i) others.data()[i] = crop.own.data()[i] && !m.own.data()[i];
    dilate_cube(others.view(), reach_vox);
    for (index_t i = 0; i < m.own.size(); ++i) m.foreign.data()[i] |= others.data()[i];
  }
  mark_container(seg, sp_params, extra_margin_vox, m.foreign);
}

// A sphere fit's centre, radius, their covariances and levels into a particle's result.
void store_sphere_fit(const SphereFit& f, ParticleResult& r) {
  r.pose.centre_vox = f.centre_vox;
  r.radius_vox = f.radius_vox;
  r.pose_cov = PoseCovariance::Zero();
  r.pose_cov.topLeftCorner<3, 3>() = f.centre_cov_vox;
  r.radius_var_vox2 = f.radius_var_vox2;
  r.centre_radius_cov_vox2 = f.centre_radius_cov_vox2;
  r.match.background_level = f.background_level;
  r.match.particle_level = f.particle_level;
}

// A hexapod's own d and L in the first pass: fitted with its pose from the template match, the neighbours masked
// (the pose is the match's; the second pass refits both with the neighbours modelled), and the overlap at that size
// (a particle far from the nominal size fails the nominal template's overlap). Unfitted when the match gave no
// levels or the fit moved the centre by a voxel or more.
void first_size_fit(ParticleCrop& crop, MaskView foreign, const TemplateModel& model, std::size_t max_voxels,
                    ParticleResult& r) {
  if (!r.pose.centre_vox.allFinite() || !(r.match.particle_level > r.match.background_level)) return;
  RefineOptions ro;
  ro.fit_size = true;
  ro.max_voxels = max_voxels;
  const PoseRefinement f = refine_pose_with_neighbours(crop.grey, crop.grey.offset(), foreign, model, r.pose,
                                                       r.match.background_level, r.match.particle_level, {}, ro);
  if (!f.size.fitted || !((f.pose.centre_vox - r.pose.centre_vox).norm() < 1.0)) return;
  r.size = f.size;
  r.size_overlap = f.overlap;
  r.size_expected_overlap = f.expected_overlap;
}

// size_sample: fit the hexapod's own size after its pose (first_size_fit); a failed match's is fitted whenever
// sizes are (AnalyzeParams::particle_size not nominal). refit_sizes: the second pass refits them.
constexpr std::size_t kDecisionVoxels = 8000;
void measure(ParticleCrop& crop, const Candidate& cand, bool crop_shared, const AnalyzeParams& p,
             const Segmentation& seg, const StarShape& shape, const TemplateModel* model, index_t reach_vox,
             bool size_sample, bool refit_sizes, ParticleResult& r) {
  const Spacing sp = crop.grey.spacing();
  const Offset lo = crop.grey.offset();
  CropMasks cm;
  crop_masks(crop, cand, crop_shared, seg, p.segment, reach_vox, 0.0, cm);
  const MaskView own = cm.own;
  const VolumeView<std::uint8_t> foreign = cm.foreign;
  const double t = seg.threshold;
  if (shape.is_sphere()) {
    const Eigen::Vector3d c0 = cand.centroid_vox;
    const SphereFit f = fit_sphere(crop.grey, lo, foreign, t, shape, sp, c0, scan_match_options(p, seg));
    store_sphere_fit(f, r);
    r.overlap = f.overlap;
    add_flag(r.flags, f.flags);
    return;
  }
  const Pose init = initial_pose(own, lo, shape, sp);
  r.match = match_template(crop.grey, lo, foreign, t, *model, init);
  r.pose = r.match.pose;
  r.pose_cov = r.match.pose_cov;
  r.overlap = r.match.overlap;
  add_flag(r.flags, r.match.flags);
  // a size the second pass refits only decides whether sizes are used: on a thinned band (σ_d about twice the
  // full band's, a few hundredths of a voxel: the decision's line lies at 5 % of d)
  if (p.particle_size != ParticleSize::nominal && (size_sample || r.failed()))
    first_size_fit(crop, foreign, *model, refit_sizes ? kDecisionVoxels : 0, r);
  // the skeleton of its own core, once: for the outputs and/or as the arm points
  std::vector<Eigen::Vector3d> skeleton;
  if (needs_skeleton(p)) skeleton = mask_points_vox(skeletonize(own, p.skeleton).view());
  // cylinder: the arms in the second pass, with the neighbours' poses (measure_arms)
  if (p.bends && p.arm_points != ArmPoints::cylinder) {
    std::vector<Eigen::Vector3d> pts;
    std::vector<double> w;
    switch (p.arm_points) {
      case ArmPoints::cylinder:
      case ArmPoints::skeleton: break;
      case ArmPoints::grey: {
        // Voxels within d/2 + 2 of each arm's core centreline, selected row by row (no distance map of the crop:
        // 12× faster than particle_grey_points at a paper-size crop, the same accuracy; bench/results/arms.md);
        // neighbours' voxels left out.
        WeightedPoints wp = arm_grey_points(crop.grey, mask_points_vox(own), r.pose.centre_vox, r.pose.R, shape, sp,
                                            0.5 * shape.d_mm / sp.x_mm + 2.0, r.match.background_level,
                                            r.match.particle_level, p.arms, {}, 0, foreign);
        pts = std::move(wp.points_vox);
        w = std::move(wp.weights);
        break;
      }
      case ArmPoints::core: pts = mask_points_vox(own); break;
    }
    r.bends = fit_arms(p.arm_points == ArmPoints::skeleton ? skeleton : pts, r.pose.centre_vox, r.pose.R, shape, sp,
                       p.arms, w);
    add_flag(r.flags, r.bends->flags);
  }
  if (p.skeletons) r.skeleton_vox = std::move(skeleton);
}

// The second pass of ArmPoints::cylinder, once every particle has a pose: the pose re-refined with the neighbours
// at their first-pass poses in the model (template_match.hpp refine_pose_with_neighbours: their blurred halo is
// explained, not mistaken for this particle's surface), then each arm's cylinder fitted with them in the model too
// (arm_cylinders.hpp) — nothing of them masked, unless a neighbour's fit failed (mask_neighbours: then the first
// pass's foreign mask). The tube wall and its halo (3 σ_e) are masked. Measured on pour-a3.3 (|bend| median / p95):
// neighbours masked as in the first pass 1.02° / 3.8°; modelled and not masked 0.44° / 2.4°; with the edge
// profile's curvature term 0.20° / 1.45°; with the wall's halo masked 0.18° / 0.64°; with the poses re-refined
// 0.106° / 0.43° (orientation 0.18° / 0.43° → 0.084° / 0.157°); straight-first arms 0.094° / 0.30°.
// own_sizes: the particles' own sizes are used (Analysis::own_sizes): the pose is refitted with its size free, from
// the first pass's size (the nominal one when that was not fitted), and the arms are fitted at it.
void measure_arms(ParticleCrop& crop, const Candidate& cand, bool crop_shared, const AnalyzeParams& p,
                  const Segmentation& seg, const StarShape& shape, const TemplateModel& model, index_t reach_vox,
                  std::span<const ContactBody> neighbours, bool mask_neighbours, bool own_sizes, ParticleResult& r) {
  // the wall (and the floor) is not in the model: its blurred halo (3 σ_e inside the inner surface) is left out
  // with it
  const double halo = 3.0 * edge_sigma_vox(p.match.psf_sigma_vox);
  CropMasks cm;
  if (mask_neighbours) {
    crop_masks(crop, cand, crop_shared, seg, p.segment, reach_vox, halo, cm);
  } else if (seg.tube || seg.floor) {  // the neighbours are in the model: only the container is left out
    cm.foreign_copy = Mask(crop.grey.shape(), crop.grey.spacing(), crop.grey.offset());
    cm.foreign = cm.foreign_copy->view();
    mark_container(seg, p.segment, halo, cm.foreign);
  }  // else nothing to leave out: no mask at all (an empty view)
  if (p.refine_with_neighbours && !r.failed()) {
    const StarShape start = r.shape(shape);
    RefineOptions ro;
    ro.own_shape = &start;
    ro.fit_size = own_sizes;
    const PoseRefinement pr =
        refine_pose_with_neighbours(crop.grey, crop.grey.offset(), cm.foreign, model, r.pose, r.match.background_level,
                                    r.match.particle_level, neighbours, ro);
    if (pr.pose.centre_vox.allFinite() && pr.pose.R.allFinite() &&
        (pr.pose.centre_vox - r.pose.centre_vox).norm() < 1.0) {
      r.pose = pr.pose;
      if (pr.pose_cov.allFinite()) r.pose_cov = pr.pose_cov;  // else (no step taken) the first pass's stands
      r.match.background_level = pr.background_level;
      r.match.particle_level = pr.particle_level;
      if (own_sizes && pr.size.fitted) r.size = pr.size, r.own_size = true;
    }
  }
  CylinderFitOptions co;
  co.psf_sigma_vox = p.match.psf_sigma_vox;
  r.bends = fit_arm_cylinders(crop.grey, cm.foreign, r.pose.centre_vox, r.pose.R, r.shape(shape), crop.grey.spacing(),
                              r.match.background_level, r.match.particle_level, p.arms, co, neighbours);
  add_flag(r.flags, r.bends->flags);
}

// The fitted sizes of one dimension (d or L, mm) over the particles: how many, p10, median, p90, the fits' median σ.
struct FittedSizes {
  std::size_t n = 0;
  double p10 = 0, median = 0, p90 = 0, median_sd = 0;
};
// A particle's fitted size is usable: its overlap at that size passes (a failed nominal match included: a particle
// far from the nominal size fails the nominal template) and it lies within 0.5–2 × the nominal d.
bool size_passes(const ParticleResult& r, const StarShape& nominal, const MatchOptions& m) {
  const double k = r.size.d_mm / nominal.d_mm;
  return r.size.fitted && r.size_overlap >= m.overlap_failed * r.size_expected_overlap && k >= 0.5 && k <= 2;
}

FittedSizes fitted_sizes(const std::vector<ParticleResult>& particles, const StarShape& nominal,
                         const MatchOptions& m, int which, double variance_factor) {
  std::vector<double> v, sd;
  for (const ParticleResult& r : particles)
    if (size_passes(r, nominal, m)) {
      v.push_back(which == 0 ? r.size.d_mm : r.size.L_mm);
      const double var = r.size.cov_mm2(which, which);
      if (std::isfinite(var)) sd.push_back(std::sqrt(std::max(0.0, variance_factor * var)));
    }
  FittedSizes f;
  f.n = v.size();
  if (v.empty()) return f;
  std::sort(v.begin(), v.end());
  auto at = [&](double q) { return v[std::size_t(std::floor(q * double(v.size() - 1) + 0.5))]; };
  f.p10 = at(0.1), f.median = at(0.5), f.p90 = at(0.9);
  std::sort(sd.begin(), sd.end());
  f.median_sd = sd.empty() ? 0.0 : sd[sd.size() / 2];
  return f;
}

// Whether the particles' own sizes are used (AnalyzeParams::particle_size, size_spread_ratio): sets
// Analysis::own_sizes and each fitted particle's own_size; returns the report's line.
// A particle takes its fitted size: its overlap and flags judged at it. A failed match only when its size passes
// (size_passes); false when it was not taken.
bool adopt_own_size(ParticleResult& r, const StarShape& shape, const MatchOptions& m) {
  if (!r.size.fitted || !std::isfinite(r.size_overlap)) return false;
  const bool pass = size_passes(r, shape, m);
  if (r.failed() && !pass) return false;
  r.own_size = true;
  r.overlap = r.size_overlap;
  remove_flag(r.flags, "failed");
  remove_flag(r.flags, "bent");
  if (!pass) add_flag(r.flags, "failed");
  if (r.overlap < m.overlap_bent * r.size_expected_overlap) add_flag(r.flags, "bent");
  return true;
}

std::string decide_own_sizes(Analysis& a, const StarShape& shape, const AnalyzeParams& p) {
  const FittedSizes d = fitted_sizes(a.particles, shape, p.match, 0, a.pose_variance_factor);
  const FittedSizes L = fitted_sizes(a.particles, shape, p.match, 1, a.pose_variance_factor);
  const double q = p.size_spread_ratio;
  auto differs = [&](const FittedSizes& f, double nominal) {
    const double noise = 3.0 * f.median_sd;
    return (f.p10 < q * f.median && f.median - f.p10 > noise) || (f.p90 > f.median / q && f.p90 - f.median > noise) ||
           (std::abs(f.median / nominal - 1) > 1 - q && std::abs(f.median - nominal) > noise);
  };
  const bool spread = d.n >= 5 && (differs(d, shape.d_mm) || differs(L, shape.L_mm));
  a.own_sizes = d.n > 0 && (p.particle_size == ParticleSize::fitted || spread);
  // each particle at its own size, its overlap and the flags judged on it (the nominal template's overlap fails a
  // particle far smaller than it): a failed match is kept when its own size passes and lies within 0.5–2 × nominal
  std::size_t rescued = 0;
  if (a.own_sizes)
    for (ParticleResult& r : a.particles) {
      const bool failed = r.failed();
      rescued += adopt_own_size(r, shape, p.match) && failed;
    }
  const std::string sizes =
      d.n == 0 ? std::string("no size fitted")
               : fmt::format("fitted d {:.4g} mm median (p10 {:.4g}, p90 {:.4g}, σ {:.2g}) against the nominal {:.4g}, "
                             "L {:.4g} (p10 {:.4g}, p90 {:.4g}, σ {:.2g}) against {:.4g}, over {} particles",
                             d.median, d.p10, d.p90, d.median_sd, shape.d_mm, L.median, L.p10, L.p90, L.median_sd,
                             shape.L_mm, d.n);
  const std::string kept = rescued ? fmt::format("; {} particles that failed the nominal template's overlap pass it at "
                                                 "their own size", rescued)
                                    : std::string();
  if (p.particle_size == ParticleSize::fitted) return sizes + ": each particle's own size used (asked for)" + kept;
  return sizes + (a.own_sizes ? fmt::format(": they differ from the nominal size beyond {:.2f} and 3 σ — each "
                                            "particle's own size used (refitted in the second pass){}", q, kept)
                              : fmt::format(": within {:.2f} of the nominal size (or of 3 σ) — the nominal size used",
                                            q));
}

// With the particles' own sizes used, a match that failed at both the nominal size and its own fitted one (a small
// particle's core is small: its first pose from it is off) is tried once more from its core with the template at the
// scan's small size (its fitted sizes' 10th percentile), its own size fitted from there; kept when that passes.
// Another pass over the crops, only when such a failure is left and the small size lies under size_spread_ratio ×
// the nominal d. Returns how many were kept.
std::size_t retry_failed_at_small_size(io::SlabReader& reader, const Segmentation& seg, const CropOptions& co,
                                       const AnalyzeParams& p, const StarShape& shape, index_t reach_vox,
                                       bool refit_sizes, const std::vector<std::vector<std::size_t>>& by_label,
                                       Analysis& a);

// The (crop, particle) pairs of a batch: each crop with the candidates of its component (several for a split one).
std::vector<std::pair<ParticleCrop*, std::size_t>> crop_jobs(std::vector<ParticleCrop>& batch,
                                                             const std::vector<std::vector<std::size_t>>& by_label) {
  std::vector<std::pair<ParticleCrop*, std::size_t>> jobs;
  for (ParticleCrop& c : batch)
    for (std::size_t i : by_label[c.label]) jobs.emplace_back(&c, i);
  return jobs;
}

// One pass over the crops for the particles `target` marks: fn(crop, i) for each, in parallel.
template <class Fn>
void for_each_target_crop(io::SlabReader& reader, const Segmentation& seg, const CropOptions& co,
                          const std::vector<std::vector<std::size_t>>& by_label, const std::vector<char>& target,
                          Fn&& fn) {
  for_each_crop(reader, seg.components, co, [&](std::vector<ParticleCrop>& batch) {
    const auto jobs = crop_jobs(batch, by_label);
#pragma omp parallel for schedule(dynamic)
    for (std::size_t j = 0; j < jobs.size(); ++j)
      if (target[jobs[j].second]) fn(*jobs[j].first, jobs[j].second);
  });
}

std::size_t retry_failed_at_small_size(io::SlabReader& reader, const Segmentation& seg, const CropOptions& co,
                                       const AnalyzeParams& p, const StarShape& shape, index_t reach_vox,
                                       bool refit_sizes, const std::vector<std::vector<std::size_t>>& by_label,
                                       Analysis& a) {
  const FittedSizes d = fitted_sizes(a.particles, shape, p.match, 0, a.pose_variance_factor);
  const FittedSizes L = fitted_sizes(a.particles, shape, p.match, 1, a.pose_variance_factor);
  std::vector<char> target(a.particles.size(), 0);
  std::size_t n = 0;
  for (std::size_t i = 0; i < a.particles.size(); ++i) n += target[i] = a.particles[i].failed();
  if (!a.own_sizes || n == 0 || d.n == 0 || !(d.p10 < p.size_spread_ratio * shape.d_mm) || !(L.p10 > d.p10))
    return 0;
  StarShape small = shape;
  small.d_mm = d.p10;
  small.L_mm = L.p10;
  const TemplateModel model = build_template(small, seg.input.spacing, scan_match_options(p, seg));
  std::vector<std::optional<ParticleResult>> retried(a.particles.size());
  for_each_target_crop(reader, seg, co, by_label, target, [&](ParticleCrop& crop, std::size_t i) {
    ParticleResult r;
    r.candidate = a.candidates.candidates[i];
    add_flag(r.flags, candidate_flags_string(r.candidate.flags));
    measure(crop, a.candidates.candidates[i], by_label[crop.label].size() > 1, p, seg, small, &model, reach_vox, true,
            refit_sizes, r);
    r.candidate.mask.reset();
    if (adopt_own_size(r, shape, p.match) && !r.failed()) retried[i] = std::move(r);
  });
  std::size_t kept = 0;
  for (std::size_t i = 0; i < retried.size(); ++i)
    if (retried[i]) a.particles[i] = std::move(*retried[i]), ++kept;
  return kept;
}

// The second pass of a sphere, once every sphere has a first fit: refined with the neighbours' balls at their first
// fits and the container (wall, floor at their own grey levels) in the model instead of masked (template_match.hpp
// refine_sphere_with_neighbours) — unless a neighbour's fit failed (mask_neighbours: then the first pass's foreign
// mask, the container modelled all the same where it is not masked).
void refine_sphere(ParticleCrop& crop, const Candidate& cand, bool crop_shared, const AnalyzeParams& p,
                   const Segmentation& seg, index_t reach_vox, std::span<const ContactBody> neighbours,
                   bool mask_neighbours, ParticleResult& r) {
  if (r.failed()) return;
  const Spacing sp = crop.grey.spacing();
  CropMasks cm;
  if (mask_neighbours) crop_masks(crop, cand, crop_shared, seg, p.segment, reach_vox, 0.0, cm);
  SphereFit first;
  first.centre_vox = r.pose.centre_vox;
  first.radius_vox = r.radius_vox;
  first.radius_mm = r.radius_vox * sp.x_mm;
  first.background_level = r.match.background_level;
  first.particle_level = r.match.particle_level;
  first.centre_cov_vox = r.pose_cov.topLeftCorner<3, 3>();
  first.radius_var_vox2 = r.radius_var_vox2;
  first.centre_radius_cov_vox2 = r.centre_radius_cov_vox2;
  if (!first.centre_vox.allFinite() || !(first.radius_mm > 0) || !(first.particle_level > first.background_level))
    return;
  SphereSurroundings s;
  s.neighbours = neighbours;
  if (seg.tube) s.tube = &*seg.tube, s.wall_level = seg.tube->wall_level;
  if (seg.floor) s.floor = &*seg.floor, s.floor_level = seg.floor->median_level;
  const SphereFit f =
      refine_sphere_with_neighbours(crop.grey, crop.grey.offset(), cm.foreign, sp, first, s, p.match);
  if (f.iterations == 0 || (f.centre_vox - first.centre_vox).norm() > 1.0) return;  // no step, or a jump: keep
  r.pose.centre_vox = f.centre_vox;
  r.radius_vox = f.radius_vox;
  r.pose_cov.topLeftCorner<3, 3>() = f.centre_cov_vox;
  r.radius_var_vox2 = f.radius_var_vox2;
  r.centre_radius_cov_vox2 = f.centre_radius_cov_vox2;
  r.match.background_level = f.background_level;
  r.match.particle_level = f.particle_level;
}

// The fraction of a crop's voxels within `radius_vox` of `centre_vox` above `threshold` (1 when none lies inside).
double ball_overlap(VolumeView<const std::uint16_t> grey, const Eigen::Vector3d& centre_vox, double radius_vox,
                    double threshold) {
  const Offset lo = grey.offset();
  index_t n = 0, above = 0;
  for (index_t i = 0; i < grey.nz(); ++i)
    for (index_t j = 0; j < grey.ny(); ++j)
      for (index_t k = 0; k < grey.nx(); ++k)
        if ((Eigen::Vector3d(double(k + lo.x), double(j + lo.y), double(i + lo.z)) - centre_vox).norm() <= radius_vox) {
          ++n;
          above += double(grey(i, j, k)) > threshold;
        }
  return n ? double(above) / double(n) : 1.0;
}

// The spheres the first pass missed (AnalyzeParams::missed_spheres; missed_spheres.hpp): one more pass over the
// crops. In each crop whose own spheres all have a first fit, the residual seeds of the grey against every fitted
// sphere reaching into it (a failed one: a ball of d/2 at its core's centroid), the container and its halo left
// out; a sphere fitted from each seed with its surroundings modelled (its candidate: the voxels within 1 of the
// seed, flagged residual_seed) is kept by the rule in pipeline.hpp and when its centre lies inside the crop (a voxel
// from its faces; the ball may reach beyond: a sphere the segmentation lost lies beside a component, at the edge of
// its crop). The new candidates and particles are appended in label order, a sphere found from two crops once (the
// same for any thread count); by_label extended. Cost: Σ over crops of (crop voxels × the balls reaching into it).
struct MissedSpheres {
  index_t seeds = 0, added = 0;
};
MissedSpheres find_missed_spheres(io::SlabReader& reader, const Segmentation& seg, const CropOptions& co,
                                  const AnalyzeParams& p, const StarShape& shape,
                                  std::vector<std::vector<std::size_t>>& by_label, Analysis& a) {
  const CandidateParams cp = candidate_params(p.segment, seg, seg.tube ? p.segment.tube_margin_vox : 0.0);
  const double r_nominal = 0.5 * shape.d_mm / seg.input.spacing.x_mm;
  ResidualBlobOptions ro;
  ro.edge_sigma_vox = edge_sigma_vox(p.match.psf_sigma_vox);
  std::vector<FittedBall> all(a.particles.size());
  std::vector<char> fitted(a.particles.size(), 0);
  for (std::size_t i = 0; i < a.particles.size(); ++i) {
    const ParticleResult& r = a.particles[i];
    fitted[i] = !r.failed() && r.radius_vox > 0 && r.pose.centre_vox.allFinite();
    all[i] = fitted[i] ? FittedBall{r.pose.centre_vox, r.radius_vox}
                       : FittedBall{a.candidates.candidates[i].centroid_vox, r_nominal};
  }
  std::vector<std::vector<std::pair<Candidate, ParticleResult>>> found(by_label.size());
  std::vector<index_t> seeds(by_label.size(), 0);
  for_each_crop(reader, seg.components, co, [&](std::vector<ParticleCrop>& batch) {
#pragma omp parallel for schedule(dynamic)
    for (std::size_t b = 0; b < batch.size(); ++b) {
      ParticleCrop& crop = batch[b];
      const auto& own = by_label[crop.label];
      if (own.empty() || !std::all_of(own.begin(), own.end(), [&](std::size_t i) { return fitted[i] != 0; })) continue;
      const Offset lo = crop.grey.offset();
      const Eigen::Vector3d box_lo(double(lo.x), double(lo.y), double(lo.z));
      const Eigen::Vector3d box_hi = box_lo + Eigen::Vector3d(double(crop.grey.nx() - 1), double(crop.grey.ny() - 1),
                                                              double(crop.grey.nz() - 1));
      auto within = [&](const Eigen::Vector3d& c, double r) {  // the ball (c, r) reaches into / lies inside the box
        return std::pair{((c - box_lo).cwiseMin(Eigen::Vector3d::Zero()) + (c - box_hi).cwiseMax(Eigen::Vector3d::Zero())).norm() < r,
                         ((c - box_lo).array() >= r).all() && ((box_hi - c).array() >= r).all()};
      };
      std::vector<FittedBall> balls;
      for (const FittedBall& f : all)
        if (within(f.centre_vox, f.radius_vox + 4.0 * ro.edge_sigma_vox).first) balls.push_back(f);
      std::vector<double> bg, contrast;
      for (const std::size_t i : own) {
        bg.push_back(a.particles[i].match.background_level);
        contrast.push_back(a.particles[i].match.particle_level - a.particles[i].match.background_level);
      }
      std::sort(bg.begin(), bg.end());
      std::sort(contrast.begin(), contrast.end());
      if (!(contrast[contrast.size() / 2] > 0)) continue;
      Mask excluded(crop.grey.shape(), crop.grey.spacing(), lo);
      mark_container(seg, p.segment, 3.0 * ro.edge_sigma_vox, excluded.view());
      const auto blobs = residual_blobs(crop.grey, excluded.view(), balls, bg[bg.size() / 2],
                                        contrast[contrast.size() / 2], ro);
      seeds[crop.label] += index_t(blobs.size());
      for (const Eigen::Vector3d& x : blobs) {
        Mask piece(crop.grey.shape(), crop.grey.spacing(), lo);
        for (index_t i = 0; i < piece.nz(); ++i)
          for (index_t j = 0; j < piece.ny(); ++j)
            for (index_t k = 0; k < piece.nx(); ++k)
              piece(i, j, k) = (Eigen::Vector3d(double(k + lo.x), double(j + lo.y), double(i + lo.z)) - x).norm() <= 1.0;
        Candidate c = candidate_from_mask(piece, seg.components, crop.label, cp, seg.tube);
        if (c.voxels == 0) continue;
        c.flags |= candidate_flag::residual_seed;
        // fitted with the spheres around it and the container in the model (refine_sphere_with_neighbours: a lost
        // sphere sits in their blur, where masking them leaves too little of it), started at the seed with the room
        // the fitted spheres leave it (a lost sphere touches one), at most d/2
        double room = r_nominal;
        for (const FittedBall& o : balls) room = std::min(room, (x - o.centre_vox).norm() - o.radius_vox);
        SphereFit first;
        first.centre_vox = x;
        first.radius_vox = std::max(0.6 * r_nominal, room);
        first.radius_mm = first.radius_vox * seg.input.spacing.x_mm;
        first.background_level = bg[bg.size() / 2];
        first.particle_level = first.background_level + contrast[contrast.size() / 2];
        std::vector<ContactBody> around;
        for (const FittedBall& o : balls) {
          ContactBody body;
          body.id = std::int64_t(around.size());
          body.centre_vox = o.centre_vox;
          body.radius_vox = o.radius_vox;
          around.push_back(body);
        }
        SphereSurroundings su;
        su.neighbours = around;
        if (seg.tube) su.tube = &*seg.tube, su.wall_level = seg.tube->wall_level;
        if (seg.floor) su.floor = &*seg.floor, su.floor_level = seg.floor->median_level;
        const SphereFit f = refine_sphere_with_neighbours(crop.grey, lo, MaskView{}, crop.grey.spacing(), first, su,
                                                          p.match, 20);
        ParticleResult r;
        r.candidate = c;
        r.candidate.mask.reset();
        add_flag(r.flags, candidate_flags_string(c.flags));
        store_sphere_fit(f, r);
        r.overlap = ball_overlap(crop.grey, f.centre_vox, f.radius_vox - 1.0, seg.threshold);
        const bool ok = f.iterations > 0 && f.converged && f.centre_vox.allFinite() &&
                        (f.centre_vox - x).norm() < r_nominal && f.radius_vox >= 0.6 * r_nominal &&
                        f.radius_vox <= 1.4 * r_nominal && within(f.centre_vox, 1.0).second &&
                        std::all_of(balls.begin(), balls.end(), [&](const FittedBall& o) {
                          return (o.centre_vox - f.centre_vox).norm() > 0.75 * (o.radius_vox + f.radius_vox);
                        });
        if (!ok) continue;
        balls.push_back({r.pose.centre_vox, r.radius_vox});
        found[crop.label].emplace_back(std::move(c), std::move(r));
      }
    }
  });
  MissedSpheres m;
  std::vector<FittedBall> added;
  for (std::size_t l = 1; l < found.size(); ++l) {
    m.seeds += seeds[l];
    for (auto& [c, r] : found[l]) {
      const bool twice = std::any_of(added.begin(), added.end(), [&](const FittedBall& o) {
        return (o.centre_vox - r.pose.centre_vox).norm() <= 0.75 * (o.radius_vox + r.radius_vox);
      });
      if (twice) continue;
      added.push_back({r.pose.centre_vox, r.radius_vox});
      c.piece = static_cast<int>(by_label[l].size());
      r.candidate.piece = c.piece;
      by_label[l].push_back(a.particles.size());
      a.candidates.candidates.push_back(std::move(c));
      a.particles.push_back(std::move(r));
      ++m.added;
    }
  }
  return m;
}

// Hexapods: the split pieces whose fit failed and whose core holds at least multi_volume_ratio × the fitted
// particles' median core (AnalyzeParams::reseed_multi_pieces: several interlocked particles the watershed could not
// separate; their one fit lands between them) are fitted again from junction seeds (junction_seeds.hpp): at each
// seed the three arm axes from the core around it, then the template match from there, with the first pass's masks.
// A fit is kept when it did not fail, converged, explains its template (overlap ≥ overlap_bent × the noise's
// expected overlap: a fit settled on the crossing arms of two neighbours does not), lies within d of its seed and
// farther than d from every fitted particle and every fit kept before. The piece's particle becomes its first kept fit; the others are appended to its
// component (their candidate a copy of the piece's, flagged junction_seed, centroid = the seed).
struct Reseeded {
  index_t pieces = 0;  // pieces looked at
  index_t fitted = 0;  // particles fitted from their seeds
};
Reseeded reseed_multi_pieces(io::SlabReader& reader, const Segmentation& seg, const CropOptions& co,
                             const AnalyzeParams& p, const StarShape& shape, const TemplateModel& model,
                             index_t reach_vox, std::vector<std::vector<std::size_t>>& by_label, Analysis& a) {
  const Spacing sp = seg.input.spacing;
  const double d_vox = shape.d_mm / sp.x_mm;
  std::vector<double> cores;
  std::vector<Eigen::Vector3d> fitted_centres;
  for (const ParticleResult& r : a.particles)
    if (!r.failed()) cores.push_back(double(r.candidate.voxels)), fitted_centres.push_back(r.pose.centre_vox);
  std::sort(cores.begin(), cores.end());
  const double one = cores.size() >= 3 ? cores[cores.size() / 2] : a.candidates.reference_core_voxels;
  std::vector<char> target(a.particles.size(), 0);
  Reseeded out;
  for (std::size_t i = 0; i < a.particles.size(); ++i) {
    target[i] = a.particles[i].failed() && double(a.candidates.candidates[i].voxels) >= p.multi_volume_ratio * one;
    out.pieces += target[i];
  }
  if (out.pieces == 0) return out;
  const double reach_core = 0.5 * shape.L_mm / sp.x_mm - seg.erosion_radius_mm / sp.x_mm;
  std::vector<std::vector<ParticleResult>> found(a.particles.size());
  for_each_target_crop(reader, seg, co, by_label, target, [&](ParticleCrop& crop, std::size_t i) {
    const Candidate& cand = a.candidates.candidates[i];
    CropMasks cm;
    crop_masks(crop, cand, by_label[crop.label].size() > 1, seg, p.segment, reach_vox, 0.0, cm);
    JunctionSeedOptions so;
    so.sigma_vox = 0.5 * d_vox;
    so.separation_vox = 2.0 * d_vox;
    so.max_seeds = int(std::lround(double(cand.voxels) / one)) + 1;
    AxesOptions ao;
    ao.inner_vox = 1.5 * d_vox;
    ao.outer_vox = std::max(ao.inner_vox + 1.0, reach_core);
    for (const JunctionSeed& s : junction_seeds(cm.own, so)) {
      const auto R = hexapod_axes_at(cm.own, s.centre_vox, sp, ao);
      if (!R) continue;
      Pose init;
      init.centre_vox = s.centre_vox;
      init.R = *R;
      ParticleResult r;
      r.match = match_template(crop.grey, crop.grey.offset(), cm.foreign, seg.threshold, model, init);
      r.pose = r.match.pose;
      r.pose_cov = r.match.pose_cov;
      r.overlap = r.match.overlap;
      add_flag(r.flags, r.match.flags);
      const auto far_from = [&](const Eigen::Vector3d& c) { return (c - r.pose.centre_vox).norm() > d_vox; };
      if (r.failed() || !r.match.converged || r.overlap < p.match.overlap_bent * r.match.expected_overlap ||
          !r.pose.centre_vox.allFinite() || (r.pose.centre_vox - s.centre_vox).norm() > d_vox ||
          !std::all_of(fitted_centres.begin(), fitted_centres.end(), far_from) ||
          !std::all_of(found[i].begin(), found[i].end(),
                       [&](const ParticleResult& o) { return far_from(o.pose.centre_vox); }))
        continue;
      r.candidate = cand;
      r.candidate.mask.reset();
      r.candidate.flags |= candidate_flag::junction_seed;
      r.candidate.centroid_vox = s.centre_vox;
      std::string flags = candidate_flags_string(r.candidate.flags);  // the candidate's first, as in measure
      add_flag(flags, r.flags);
      r.flags = std::move(flags);
      found[i].push_back(std::move(r));
    }
  });
  std::vector<Eigen::Vector3d> added;  // across pieces: one particle found from two pieces is kept once
  for (std::size_t i = 0; i < found.size(); ++i) {
    bool first = true;
    for (ParticleResult& r : found[i]) {
      if (std::any_of(added.begin(), added.end(),
                      [&](const Eigen::Vector3d& c) { return (c - r.pose.centre_vox).norm() <= d_vox; }))
        continue;
      added.push_back(r.pose.centre_vox);
      ++out.fitted;
      if (first) {  // the piece's own particle
        a.particles[i] = std::move(r);
        first = false;
        continue;
      }
      Candidate c = a.candidates.candidates[i];  // with the piece's mask: the second pass's own core
      c.flags |= candidate_flag::junction_seed;
      c.centroid_vox = r.candidate.centroid_vox;
      c.piece = static_cast<int>(by_label[c.label].size());
      r.candidate.piece = c.piece;
      by_label[c.label].push_back(a.particles.size());
      a.candidates.candidates.push_back(std::move(c));
      a.particles.push_back(std::move(r));
    }
  }
  return out;
}

// For each body, the other bodies whose centres are closer than `reach_vox` (sorted by z, a sweep over the window).
std::vector<std::vector<std::size_t>> neighbour_lists(const std::vector<ContactBody>& bodies, double reach_vox) {
  std::vector<std::size_t> order(bodies.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return bodies[a].centre_vox.z() < bodies[b].centre_vox.z() || (bodies[a].centre_vox.z() == bodies[b].centre_vox.z() && a < b);
  });
  std::vector<std::vector<std::size_t>> out(bodies.size());
  for (std::size_t oi = 0; oi < order.size(); ++oi)
    for (std::size_t oj = oi + 1; oj < order.size(); ++oj) {
      const std::size_t i = order[oi], j = order[oj];
      if (bodies[j].centre_vox.z() - bodies[i].centre_vox.z() >= reach_vox) break;
      if ((bodies[j].centre_vox - bodies[i].centre_vox).norm() < reach_vox) {
        out[i].push_back(j);
        out[j].push_back(i);
      }
    }
  for (auto& v : out) std::sort(v.begin(), v.end());
  return out;
}

// One more pass over the crops, each particle with its usable neighbours (centres closer than reach_vox; failed
// fits left out, any_failed then true): the second passes and the edge width.
template <class Fn>
void for_each_with_neighbours(io::SlabReader& reader, const Segmentation& seg, const CropOptions& co,
                              const std::vector<std::vector<std::size_t>>& by_label,
                              const std::vector<ContactBody>& bodies, const std::vector<char>& usable,
                              double reach_vox, Fn&& fn) {
  const auto near = neighbour_lists(bodies, reach_vox);
  for_each_crop(reader, seg.components, co, [&](std::vector<ParticleCrop>& batch) {
    const auto jobs = crop_jobs(batch, by_label);
#pragma omp parallel for schedule(dynamic)
    for (std::size_t j = 0; j < jobs.size(); ++j) {
      const std::size_t i = jobs[j].second;
      std::vector<ContactBody> nb;
      bool any_failed = false;
      for (std::size_t k : near[i]) {
        if (usable[k]) nb.push_back(bodies[k]);
        any_failed = any_failed || !usable[k];
      }
      fn(*jobs[j].first, i, by_label[jobs[j].first->label].size() > 1, std::span<const ContactBody>(nb), any_failed);
    }
  });
}

// The edge width's sample options (edge_profile.hpp): margins for the assumed blur; about 400 000 samples in all (240
// particles of the 1500³ scan at 6000 each: 1.1 million, σ_e ± 0.001 voxel), at most 6000 and at least 1000 per
// particle.
EdgeSampleOptions edge_sample_options(const AnalyzeParams& p, std::size_t n_particles) {
  EdgeSampleOptions eo;
  eo.edge_sigma_vox = edge_sigma_vox(p.match.psf_sigma_vox);
  eo.max_samples = std::clamp<std::size_t>(400000 / std::max<std::size_t>(1, n_particles), 1000, 6000);
  return eo;
}

// The body whose caps the edge width samples: the fitted particle (a hexapod's arm tips in the fitted arm directions
// when the bends were measured, body_from_fit; a sphere at its fitted radius); none when the fit failed.
std::optional<ContactBody> edge_body(const ParticleResult& r, std::size_t i, const StarShape& shape, double x_mm) {
  if (r.failed() || !r.pose.centre_vox.allFinite()) return std::nullopt;
  ContactBody b = r.bends ? body_from_fit(std::int64_t(i), r.pose, *r.bends, r.shape(shape), x_mm)
                          : body_from_pose(std::int64_t(i), r.pose, r.shape(shape), x_mm);
  if (shape.is_sphere()) b.radius_vox = r.radius_vox;
  if (!(b.radius_vox > 0)) return std::nullopt;
  return b;
}

// One particle's cap samples in its crop, clear of its neighbours' bodies, the first pass's foreign mask (the
// neighbours' cores grown by reach_vox — components that are no body, a failed fit —, the container and its halo of
// 3 σ_e) left out.
std::vector<EdgeSamples> particle_edge_samples(ParticleCrop& crop, const Candidate& cand, bool shared,
                                               const Segmentation& seg, const AnalyzeParams& p, index_t reach_vox,
                                               const ContactBody& body, std::span<const ContactBody> nb,
                                               const EdgeSampleOptions& eo) {
  CropMasks cm;
  crop_masks(crop, cand, shared, seg, p.segment, reach_vox, 3.0 * eo.edge_sigma_vox, cm);
  return edge_samples(crop.grey, crop.grey.offset(), cm.foreign, body, nb, eo);
}

// The samples in a pass of their own, for runs without a second pass over the crops (bends not fitted by cylinders,
// spheres without the refit): every fitted body against the others.
std::vector<std::vector<EdgeSamples>> edge_samples_pass(io::SlabReader& reader, const Analysis& a, const StarShape& shape,
                                                        const AnalyzeParams& p, const CropOptions& co,
                                                        const std::vector<std::vector<std::size_t>>& by_label,
                                                        index_t reach_vox, const EdgeSampleOptions& eo) {
  const Segmentation& seg = a.segmentation;
  const double x_mm = seg.input.spacing.x_mm;
  std::vector<ContactBody> bodies(a.particles.size());
  std::vector<char> usable(a.particles.size(), 0);
  for (std::size_t i = 0; i < a.particles.size(); ++i) {
    const std::optional<ContactBody> b = edge_body(a.particles[i], i, shape, x_mm);
    usable[i] = b.has_value();
    bodies[i] = b ? *b : body_from_pose(std::int64_t(i), a.particles[i].pose, a.particles[i].shape(shape), x_mm);
    if (!usable[i]) bodies[i].centre_vox = a.candidates.candidates[i].centroid_vox;
  }
  // a neighbour whose solid can come within the margin of a sample
  double bounding_mm = bounding_radius_mm(shape);
  for (const ParticleResult& r : a.particles) bounding_mm = std::max(bounding_mm, bounding_radius_mm(r.shape(shape)));
  const double reach = 2.0 * bounding_mm / x_mm +
                       eo.band_vox + eo.margin_sigmas * eo.edge_sigma_vox + 1.0;
  std::vector<std::vector<EdgeSamples>> samples(a.particles.size());
  for_each_with_neighbours(reader, seg, co, by_label, bodies, usable, reach,
                           [&](ParticleCrop& crop, std::size_t i, bool shared, std::span<const ContactBody> nb,
                               bool /*any_failed: the first pass's mask holds a failed fit's region*/) {
                             if (usable[i])
                               samples[i] = particle_edge_samples(crop, a.candidates.candidates[i], shared, seg, p,
                                                                  reach_vox, bodies[i], nb, eo);
                           });
  return samples;
}

// The scan's edge width from the particles' samples (in particle order), its σ scaled for correlated noise.
EdgeWidthFit edge_width_from(std::vector<std::vector<EdgeSamples>>& samples, const EdgeSampleOptions& eo,
                             double pose_variance_factor) {
  std::vector<EdgeSamples> groups;
  for (auto& g : samples)
    for (EdgeSamples& e : g) groups.push_back(std::move(e));
  EdgeWidthOptions wo;
  wo.start_edge_sigma_vox = eo.edge_sigma_vox;
  EdgeWidthFit f = fit_edge_width(groups, wo);
  f.edge_sigma_sd_vox *= std::sqrt(pose_variance_factor);  // correlated noise (noise.hpp)
  f.psf_sigma_sd_vox *= std::sqrt(pose_variance_factor);
  // The margins follow the assumed blur only. Chosen again with a measured wider one they leave too few samples on
  // small caps: the pour-a3.3 scene rendered at PSF σ 1.8 read 1.80 ± 0.03 from 110 caps with the margins of σ 1,
  // 1.54 ± 0.39 from 25 caps with those of σ 1.8.
  return f;
}

// The run report's line: the measured edge width against the one the fits assume.
std::string describe_edge_width(const EdgeWidthFit& f, double assumed_psf_sigma_vox) {
  if (!f.measured()) return "not measured: no fitted particle has enough samples clear of its neighbours";
  std::string s = fmt::format("σ_e = {:.3f} ± {:.3f} voxel from {} particles ({} profiles, {} samples): PSF σ {:.2f} "
                              "voxel; the fits assume {:.2f} (σ_e {:.3f})",
                              f.edge_sigma_vox, f.edge_sigma_sd_vox, f.particles, f.profiles, f.samples, f.psf_sigma_vox,
                              assumed_psf_sigma_vox, edge_sigma_vox(assumed_psf_sigma_vox));
  const double ratio = f.edge_sigma_vox / edge_sigma_vox(assumed_psf_sigma_vox);
  if ((ratio > 1.2 || ratio < 1 / 1.2) && std::abs(f.edge_sigma_vox - edge_sigma_vox(assumed_psf_sigma_vox)) >
                                              3 * f.edge_sigma_sd_vox)
    s += fmt::format(" — the scan's blur differs from the fits' by a factor {:.2f} in σ_e: --psf-sigma-vox {:.2f} "
                     "matches it", ratio, f.psf_sigma_vox);
  return s;
}

double median_of(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// What the scan's measured noise correlation does to the fits' white-noise variances (noise.hpp; 1 without a
// measurement, e.g. in manual threshold mode).
double pose_variance_factor(const Segmentation& seg, const AnalyzeParams& p) {
  return correlated_noise_variance_factor(seg.noise.correlation_sigma_vox, edge_sigma_vox(p.match.psf_sigma_vox));
}

// The fitted spheres' radii: how many, their 10th percentile over their median (1 when fewer than two), and the
// median of the fits' own standard deviations (voxels, scaled by variance_factor: the noise correlation's).
struct SizeSpread {
  std::size_t n = 0;
  double p10_over_median = 1, median_vox = 0, p10_vox = 0, median_sd_vox = 0;
};
SizeSpread fitted_radius_spread(const std::vector<ParticleResult>& particles, double variance_factor) {
  std::vector<double> r, sd;
  for (const ParticleResult& p : particles)
    if (!p.failed() && p.radius_vox > 0) {
      r.push_back(p.radius_vox);
      if (std::isfinite(p.radius_var_vox2)) sd.push_back(std::sqrt(std::max(0.0, variance_factor * p.radius_var_vox2)));
    }
  SizeSpread s;
  s.n = r.size();
  if (r.size() < 2) return s;
  std::sort(r.begin(), r.end());
  s.median_vox = r[r.size() / 2];
  s.p10_vox = r[std::size_t(std::floor(0.1 * double(r.size() - 1)))];
  s.p10_over_median = s.p10_vox / s.median_vox;
  s.median_sd_vox = median_of(sd);
  return s;
}

// Contacts between the fitted particles (the poses' capsule models own the voxels: the fitted arm lines, fitted
// with the neighbours blanked, lose contacts) by the local box test, at the paper's thresholds and the contrast
// threshold. Particles whose fit failed take no part.
ContactResult find_contacts(io::SlabReader& reader, const Analysis& a, const StarShape& shape, const AnalyzeParams& p) {
  const Spacing sp = a.segmentation.input.spacing;
  ContactResult c;
  std::vector<ContactBody> bodies;
  std::vector<double> bg, pk;
  c.pose_variance_factor = a.pose_variance_factor;
  for (const ParticleResult& r : a.particles) {
    if (r.failed()) continue;
    ContactBody b = body_from_pose(r.id, r.pose, r.shape(shape), sp.x_mm);
    if (shape.is_sphere()) b.radius_vox = r.radius_vox;
    b.pose_cov = c.pose_variance_factor * r.pose_cov;
    // a hexapod's own d: its radius' variance (d/2, in voxels)
    const double own_var_vox2 = r.own_size && std::isfinite(r.size.cov_mm2(0, 0))
                                    ? 0.25 * r.size.cov_mm2(0, 0) / (sp.x_mm * sp.x_mm) : 0.0;
    b.radius_var_vox2 = c.pose_variance_factor * (r.radius_var_vox2 + own_var_vox2) +
                        p.contact.surface_sd_vox * p.contact.surface_sd_vox;
    b.centre_radius_cov_vox2 = c.pose_variance_factor * r.centre_radius_cov_vox2;
    bodies.push_back(std::move(b));
    bg.push_back(r.match.background_level);
    pk.push_back(r.match.particle_level);
  }
  c.bodies = static_cast<index_t>(bodies.size());
  const double d_vox = shape.d_mm / sp.x_mm;
  c.contacts = detect_contacts(reader, bodies, d_vox, a.segmentation.tube, p.contact, p.segment.slab_slices,
                               a.segmentation.floor);
  const double b = median_of(bg), q = median_of(pk);
  // wall and floor contacts judged on the container's own contrast (a container lighter than the particles)
  c.levels.background = b;
  c.levels.particle = q;
  if (a.segmentation.tube) c.levels.wall = a.segmentation.tube->wall_level;
  if (a.segmentation.floor) c.levels.floor = a.segmentation.floor->median_level;
  std::tie(c.wall_on_own_contrast, c.floor_on_own_contrast) = judge_containers_on_own_contrast(c.contacts, c.levels);
  const auto median = static_cast<std::int64_t>(a.segmentation.threshold);
  SupportRule rule;
  if (a.segmentation.floor) rule.floor_z_vox = a.segmentation.floor->z_vox;
  c.range = contact_threshold_range(c.contacts, bodies, d_vox, median, rule);
  const std::int64_t contrast = std::isfinite(b) && std::isfinite(q) && q != b
                                    ? contrast_threshold(b, q, p.contact_fraction)
                                    : median;
  c.thresholds = {c.range.min, c.range.median, c.range.max, contrast};
  c.threshold_names = {"min", "median", "max", "contrast"};
  c.primary = 3;
  c.sweep = sweep_thresholds(c.contacts, c.bodies, c.thresholds);
  c.z_range = contact_number_range(c.contacts, c.bodies, c.primary_threshold());
  c.z_range_with_walls = contact_number_range(c.contacts, c.bodies, c.primary_threshold(), true);
  return c;  // detect_contacts gives the bodies' ids = the particle ids
}

}  // namespace

namespace {

// The stages after the segmentation measure in voxels of one size (d_vox = d / x_mm; capsules, contact boxes and arm
// fits in voxel units): cubic voxels only. The segmentation alone (ct segment) is exact for any spacing.
void check_cubic(const io::VolumeInfo& info) {
  if (const Spacing& in = info.spacing; std::abs(in.y_mm / in.x_mm - 1) > 1e-3 || std::abs(in.z_mm / in.x_mm - 1) > 1e-3)
    throw ParameterError(fmt::format("{}: voxels of {} × {} × {} mm (z y x) are not cubic; the analysis needs cubic "
                                     "voxels (resample the volume, or give --voxel-mm if the file's size is wrong)",
                                     info.source, in.z_mm, in.y_mm, in.x_mm));
}

// The analysis on a reader the caller has chosen (the file, or the scan held in memory).
Analysis analyze_scan(io::SlabReader& reader, const AnalyzeParams& p, RunReport& report);

// The particles whose fits did not fail.
std::ptrdiff_t fitted_particles(const Analysis& x) {
  return std::count_if(x.particles.begin(), x.particles.end(), [](const ParticleResult& r) { return !r.failed(); });
}

// AnalyzeParams::fragmented_core_fraction: the second analysis, on the smoothed scan's segmentation, when the first
// one's cores lay too much in specks; it is returned when it fits more particles (else `a` is marked and nullopt).
std::optional<Analysis> rerun_if_fragmented(io::SlabReader& reader, const AnalyzeParams& p, RunReport& report,
                                            Analysis& a) {
  const Segmentation& seg = a.segmentation;
  const double f = speck_fraction(seg);
  if (p.fragmented_core_fraction <= 0 || seg.denoised || !seg.not_measured.empty() ||
      p.segment.threshold_mode == ThresholdMode::manual || p.segment.denoise_below_cnr <= 0) {
    report.skip("fragmented cores", seg.denoised ? "segmented on the smoothed scan already"
                                                 : "not asked for (or a manual threshold, or no smoothing)");
    return std::nullopt;
  }
  if (f <= p.fragmented_core_fraction) {
    report.skip("fragmented cores", fmt::format("{:.2f} % of the core voxels in specks (≤ {:g} %)", 100 * f,
                                                100 * p.fragmented_core_fraction));
    return std::nullopt;
  }
  const std::string why = fmt::format("{:.2f} % of the core voxels in specks (> {:g} %): the analysis again with the "
                                      "segmentation on the smoothed scan",
                                      100 * f, 100 * p.fragmented_core_fraction);
  report.run("fragmented cores", [&] { report.note("fragmented cores", why); });
  AnalyzeParams q = p;
  q.segment.denoise_below_cnr = std::numeric_limits<double>::infinity();
  Analysis b = analyze_scan(reader, q, report);
  const auto n_first = fitted_particles(a), n_second = fitted_particles(b);
  const bool second = n_second > n_first;
  // the verdict after the second analysis's stages (which hold a "fragmented cores" line of their own)
  report.run("fragmented cores", [&] {
    report.note("fragmented cores", fmt::format("the second analysis (smoothed scan) fitted {} particles, the first "
                                                "{}: the {} kept",
                                                n_second, n_first, second ? "second" : "first"));
  });
  if (!second) {
    a.fragmented_rerun_rejected = true;
    return std::nullopt;
  }
  b.fragmented_rerun = true;
  return b;
}

Analysis analyze_scan(io::SlabReader& reader, const AnalyzeParams& p, RunReport& report) {
  Analysis a;
  a.segmentation = segment_scan(reader, p.segment, report);
  a.pose_variance_factor = pose_variance_factor(a.segmentation, p);
  const Segmentation& seg = a.segmentation;
  const Spacing sp = seg.input.spacing;
  const bool sphere = p.segment.L_mm <= p.segment.d_mm;
  const StarShape shape = StarShape::from_d_L(p.segment.d_mm, p.segment.L_mm);

  report.run("candidates", [&] {
    CandidateParams cp = candidate_params(p.segment, seg, seg.tube ? p.segment.tube_margin_vox : 0.0);
    cp.multi_volume_ratio = p.multi_volume_ratio;
    cp.split = p.split;
    a.candidates = find_candidates(seg.components, cp, seg.tube);
    index_t multi = 0, pieces = 0, truncated = 0;
    for (const Candidate& c : a.candidates.candidates) {
      multi += c.multi() && c.piece <= 0;
      pieces += c.piece >= 0;
      truncated += c.truncated();
    }
    report.note("candidates", fmt::format("{} candidates from {} components: {} split pieces, {} truncated "
                                          "(reference core {:.0f} voxels)",
                                          a.candidates.candidates.size(), seg.components.n_components, pieces,
                                          truncated, a.candidates.reference_core_voxels));
  });

  // Per-particle stages on crops from one more pass.
  std::optional<TemplateModel> model;
  if (!sphere) model = report.run("template", [&] { return build_template(shape, sp, scan_match_options(p, seg)); });
  else report.skip("template", "spheres: centre and radius fit, no orientation");
  if (sphere) report.skip("bends", "spheres have no arms");
  else if (!p.bends) report.skip("bends", "not asked for");
  const bool skeletons = !sphere && needs_skeleton(p);
  if (sphere)
    report.skip("skeleton", "spheres have no arms: no skeleton");
  else if (!skeletons)
    report.skip("skeleton", fmt::format("skeletons not asked for, {}",
                                        p.bends ? fmt::format("arm points from {}", arm_points_name(p.arm_points))
                                                : std::string("no bends measured")));

  std::vector<std::vector<std::size_t>> by_label(static_cast<std::size_t>(seg.components.n_components) + 1);
  for (std::size_t i = 0; i < a.candidates.candidates.size(); ++i)
    by_label[a.candidates.candidates[i].label].push_back(i);
  a.particles.resize(a.candidates.candidates.size());
  const index_t reach = static_cast<index_t>(std::ceil(seg.erosion_radius_mm / sp.x_mm)) + 1;
  const std::string stage = sphere ? std::string("pose (sphere fit)")
                                   : std::string("pose") + (skeletons ? "+skeleton" : "") + (p.bends ? "+bends" : "");
  // the edge width's samples, taken in the second pass when there is one (edge_folded), else in a pass of their own
  const EdgeSampleOptions edge_options = edge_sample_options(p, a.particles.size());
  std::vector<std::vector<EdgeSamples>> edge(a.particles.size());
  bool edge_folded = false;
  CropOptions co;
  co.pad_vox = reach + 4 + static_cast<index_t>(std::ceil(3 * p.match.psf_sigma_vox));
  co.foreign_reach_vox = reach;
  co.slab_slices = p.segment.slab_slices;
  std::string size_note;  // hexapods: the particle size's decision (stage "particle size")
  // Sizes in the first pass: of every particle when asked for (fitted) or when no second pass will refit them; else
  // of every size_stride-th candidate (about kSizeSample) and of the failed matches — enough to decide; the second
  // pass then fits every particle's when they are used.
  constexpr std::size_t kSizeSample = 24;
  const bool second_pass = p.bends && p.arm_points == ArmPoints::cylinder && p.refine_with_neighbours;
  const std::size_t size_stride = p.particle_size == ParticleSize::fitted || !second_pass
                                      ? 1
                                      : std::max<std::size_t>(1, a.candidates.candidates.size() / kSizeSample);
  report.run(stage, [&] {
    for_each_crop(reader, seg.components, co, [&](std::vector<ParticleCrop>& batch) {
      const auto jobs = crop_jobs(batch, by_label);
#pragma omp parallel for schedule(dynamic)
      for (std::size_t j = 0; j < jobs.size(); ++j) {
        const std::size_t i = jobs[j].second;
        ParticleResult& r = a.particles[i];
        r.candidate = a.candidates.candidates[i];
        add_flag(r.flags, candidate_flags_string(r.candidate.flags));
        const bool shared = by_label[jobs[j].first->label].size() > 1;
        measure(*jobs[j].first, a.candidates.candidates[i], shared, p, seg, shape, model ? &*model : nullptr, reach,
                i % size_stride == 0, second_pass, r);
        r.candidate.mask.reset();
      }
    });
    std::optional<MissedSpheres> missed;
    if (sphere && p.missed_spheres) {
      missed = find_missed_spheres(reader, seg, co, p, shape, by_label, a);
      edge.resize(a.particles.size());
    }
    // the arms of a reseeded particle are fitted in the second pass (the first pass's arm modes are not rerun)
    std::optional<Reseeded> reseeded;
    if (!sphere && p.reseed_multi_pieces && (!p.bends || p.arm_points == ArmPoints::cylinder)) {
      reseeded = reseed_multi_pieces(reader, seg, co, p, shape, *model, reach, by_label, a);
      edge.resize(a.particles.size());
    }
    if (!sphere && p.particle_size != ParticleSize::nominal) {
      size_note = decide_own_sizes(a, shape, p);
      if (const std::size_t k = retry_failed_at_small_size(reader, seg, co, p, shape, reach, second_pass, by_label, a))
        size_note += fmt::format("; {} failed matches fitted from the template at the scan's small size", k);
    }
    auto with_neighbours = [&](const std::vector<ContactBody>& bodies, const std::vector<char>& usable,
                               double reach_vox, auto&& fn) {
      for_each_with_neighbours(reader, seg, co, by_label, bodies, usable, reach_vox, fn);
    };
    // spheres: the second pass, sphere_passes sweeps, each from the sweep before (Jacobi: the same for any thread
    // count); the neighbours as balls at their last fits (failed fits left out: their region stays masked). Each sweep
    // moves the spheres about a quarter of the sweep before (150 spheres at CNR 8: median 0.13, 0.03, 0.008 voxel).
    for (int sweep = 0; sphere && p.refine_with_neighbours && sweep < p.sphere_passes; ++sweep) {
      std::vector<ContactBody> bodies(a.particles.size());
      std::vector<char> usable(a.particles.size(), 0);
      double r_max = 0.5 * shape.d_mm / sp.x_mm;
      for (std::size_t i = 0; i < a.particles.size(); ++i) {
        bodies[i] = body_from_pose(std::int64_t(i), a.particles[i].pose, shape, sp.x_mm);
        bodies[i].radius_vox = a.particles[i].radius_vox;
        usable[i] = !a.particles[i].failed() && a.particles[i].radius_vox > 0 &&
                    a.particles[i].pose.centre_vox.allFinite();
        if (usable[i]) r_max = std::max(r_max, a.particles[i].radius_vox);
        // a failed fit may have wandered off: its neighbours are found by its core's centroid (and mask it)
        else bodies[i].centre_vox = a.candidates.candidates[i].centroid_vox;
      }
      // a neighbour within reach of the band (3 σ_e) and its own blur (5 σ_e)
      with_neighbours(bodies, usable, 2.0 * r_max + 9.0 * edge_sigma_vox(p.match.psf_sigma_vox) + 1.0,
                      [&](ParticleCrop& crop, std::size_t i, bool shared, std::span<const ContactBody> nb,
                          bool any_failed) {
                        refine_sphere(crop, a.candidates.candidates[i], shared, p, seg, reach, nb, any_failed,
                                      a.particles[i]);
                        if (p.edge_width && sweep + 1 == p.sphere_passes)  // the last sweep: the final fits
                          if (const auto b = edge_body(a.particles[i], i, shape, sp.x_mm))
                            edge[i] = particle_edge_samples(crop, a.candidates.candidates[i], shared, seg, p, reach, *b,
                                                            nb, edge_options);
                      });
      edge_folded = p.edge_width;
    }
    if (!sphere && p.bends && p.arm_points == ArmPoints::cylinder) {
      // the neighbours of each particle as straight bodies at their fitted poses (failed fits left out: their
      // region stays masked)
      std::vector<ContactBody> bodies(a.particles.size());
      std::vector<char> usable(a.particles.size(), 0);
      double bounding_vox = bounding_radius_mm(shape) / sp.x_mm;
      for (std::size_t i = 0; i < a.particles.size(); ++i) {
        const StarShape own = a.particles[i].shape(shape);
        bodies[i] = body_from_pose(std::int64_t(i), a.particles[i].pose, own, sp.x_mm);
        usable[i] = !a.particles[i].failed();
        if (usable[i]) bounding_vox = std::max(bounding_vox, bounding_radius_mm(own) / sp.x_mm);
      }
      with_neighbours(bodies, usable, 2.0 * bounding_vox + 2.0 * co.pad_vox,
                      [&](ParticleCrop& crop, std::size_t i, bool shared, std::span<const ContactBody> nb,
                          bool any_failed) {
                        measure_arms(crop, a.candidates.candidates[i], shared, p, seg, shape, *model, reach, nb,
                                     any_failed, a.own_sizes, a.particles[i]);
                        if (p.edge_width)  // its final pose and arms, the neighbours at their first-pass poses
                          if (const auto b = edge_body(a.particles[i], i, shape, sp.x_mm))
                            edge[i] = particle_edge_samples(crop, a.candidates.candidates[i], shared, seg, p, reach, *b,
                                                            nb, edge_options);
                      });
      edge_folded = p.edge_width;
    }
    for (std::size_t i = 0; i < a.particles.size(); ++i) {
      a.particles[i].id = static_cast<int>(i);
      if (a.particles[i].own_size) add_flag(a.particles[i].flags, "own_size");
    }
    index_t low = 0;
    for (const auto& r : a.particles) low += r.overlap < p.match.overlap_bent;
    const bool second = !sphere && p.bends && p.arm_points == ArmPoints::cylinder;
    const bool second_sphere = sphere && p.refine_with_neighbours && p.sphere_passes > 0;
    // the voxels one pass's crops span (each pass reads them and builds masks on them): the stage's work, against
    // d³ per particle (bench/RESULTS.md, the paper-scale table)
    std::vector<double> box_voxels;
    for (index_t l = 1; l <= seg.components.n_components; ++l)
      box_voxels.push_back(double(crop_box(seg.components, std::uint32_t(l), co.pad_vox).second.size()));
    std::sort(box_voxels.begin(), box_voxels.end());
    const double box_sum = std::accumulate(box_voxels.begin(), box_voxels.end(), 0.0);
    const double box_median = box_voxels.empty() ? 0.0 : box_voxels[box_voxels.size() / 2];
    const std::string missed_note =
        missed ? fmt::format("; {} spheres added from {} seeds in the grey the first fits leave unexplained",
                             missed->added, missed->seeds)
        : reseeded && reseeded->pieces > 0
            ? fmt::format("; {} particles fitted from junction seeds in {} failed pieces of several particles' core",
                          reseeded->fitted, reseeded->pieces)
            : std::string();
    report.note(stage, fmt::format("{} particles, {} with overlap < {:.2f}{}{}; crops {:.3g} voxels a pass (a box's "
                                   "median {:.3g})",
                                   a.particles.size(), low, p.match.overlap_bent, missed_note,
                                   second ? fmt::format("; second pass: {}arm cylinders with the neighbours modelled",
                                                        p.refine_with_neighbours ? "poses re-refined, " : "")
                                   : second_sphere ? fmt::format("; second pass ({} sweep{}): each sphere with its "
                                                                 "neighbours and the container modelled",
                                                                 p.sphere_passes, p.sphere_passes > 1 ? "s" : "")
                                                   : std::string(),
                                   box_sum, box_median));
  });
  if (sphere)
    report.skip("particle size", "spheres: each sphere's radius is fitted");
  else if (p.particle_size == ParticleSize::nominal)
    report.skip("particle size", "the nominal d and L for every particle (asked for)");
  else  // its fits ran per particle in the stage above
    report.run("particle size", [&] { report.note("particle size", size_note); });
  if (skeletons)  // its work was done per particle in the stage above (and its time is that stage's)
    report.run("skeleton", [&] {
      std::size_t voxels = 0;
      for (const ParticleResult& r : a.particles) voxels += r.skeleton_vox.size();
      report.note("skeleton", p.skeletons ? fmt::format("{} voxels of {} particles' cores (Lee thinning, in '{}')",
                                                        voxels, a.particles.size(), stage)
                                          : fmt::format("each core's, for the arm points (in '{}'; not kept)", stage));
    });
  if (std::optional<Analysis> b = rerun_if_fragmented(reader, p, report, a)) return std::move(*b);
  if (sphere && p.polydisperse_erosion_fraction > 0 && !p.segment.erosion_radius_vox &&
      p.segment.erosion_fraction == SegmentParams{}.erosion_fraction) {
    const SizeSpread s = fitted_radius_spread(a.particles, a.pose_variance_factor);
    // a spread the fits' own uncertainty does not explain
    if (s.n >= 5 && s.p10_over_median < p.polydisperse_p10_ratio &&
        s.median_vox - s.p10_vox > 3.0 * s.median_sd_vox) {
      const std::string why = fmt::format("fitted radii's p10 / median {:.3f} < {:g} ({} spheres; median − p10 = "
                                          "{:.2f} voxel, the fits' σ {:.3f}): the analysis again with the erosion at "
                                          "{:g} d",
                                          s.p10_over_median, p.polydisperse_p10_ratio, s.n, s.median_vox - s.p10_vox,
                                          s.median_sd_vox, p.polydisperse_erosion_fraction);
      report.run("polydisperse spheres", [&] { report.note("polydisperse spheres", why); });
      AnalyzeParams q = p;
      q.segment.erosion_fraction = p.polydisperse_erosion_fraction;
      q.polydisperse_erosion_fraction = 0;  // one second analysis, never a third
      // The second analysis is there to find the small spheres the first one's erosion lost: it is kept only when
      // it fits more spheres. (Correlated noise can join the cores at the lower erosion into a few components whose
      // split pieces fit worse — held-out h102: 35 → 3 components, 37 spheres either way, centre median 0.17 →
      // 0.33 voxel.) The first analysis is held meanwhile (its particles and component runs, no volume).
      Analysis b = analyze_scan(reader, q, report);
      const auto n_first = fitted_particles(a), n_second = fitted_particles(b);
      if (n_second <= n_first) {
        report.note("polydisperse spheres",
                    fmt::format("{}; the second analysis fitted {} spheres, the first {}: the first kept", why,
                                n_second, n_first));
        a.polydisperse_rerun_rejected = true;
      } else {
        b.polydisperse_rerun = true;
        return b;
      }
    } else {
      report.skip("polydisperse spheres",
                  fmt::format("fitted radii's p10 / median {:.3f} ({} spheres; median − p10 = {:.2f} voxel, the fits' "
                              "σ {:.3f}): one size (the line: < {:g} and more than 3 σ)",
                              s.p10_over_median, s.n, s.median_vox - s.p10_vox, s.median_sd_vox,
                              p.polydisperse_p10_ratio));
    }
  }
  if (!p.edge_width) {
    report.skip("edge width", "not asked for");
  } else if (a.particles.empty()) {
    report.skip("edge width", "no particles");
  } else {
    a.edge_width = report.run("edge width", [&] {
      if (!edge_folded) edge = edge_samples_pass(reader, a, shape, p, co, by_label, reach, edge_options);
      return edge_width_from(edge, edge_options, a.pose_variance_factor);
    });
    report.note("edge width", describe_edge_width(*a.edge_width, p.match.psf_sigma_vox) +
                                  (edge_folded ? fmt::format(" (samples taken in '{}')", stage) : std::string()));
  }
  if (!p.contacts) {
    report.skip("contacts", "not asked for");
  } else if (a.particles.empty()) {
    report.skip("contacts", "no particles");
  } else {
    a.contacts = report.run("contacts", [&] { return find_contacts(reader, a, shape, p); });
    const ContactResult& c = *a.contacts;
    const ThresholdStats& s = c.sweep[c.primary];
    report.note("contacts", fmt::format("{} candidates; at the contrast threshold {}: {} contacts, {} with the wall, "
                                        "{}<Z> = {:.2f} (range {:.2f}–{:.2f} over {} undecidable pairs, expected "
                                        "{:.2f}); thresholds min/median/max {}/{}/{} ({})",
                                        c.contacts.size(), s.threshold, s.contacts, s.wall_contacts,
                                        a.segmentation.floor ? fmt::format("{} with the floor, ", s.floor_contacts)
                                                             : std::string(),
                                        s.mean_z, c.z_range.mean_z_min, c.z_range.mean_z_max, c.z_range.undecidable,
                                        c.z_range.mean_z_expected,
                                        c.range.min, c.range.median, c.range.max, c.range.rule));
  }
  if (!p.analyses) {
    report.skip("analyses", "not asked for");
  } else if (sphere || !p.bends) {
    report.skip("analyses", sphere ? "spheres: no bend angles to rank" : "no bend angles (bends not asked for)");
  } else if (a.particles.empty()) {
    report.skip("analyses", "no particles");
  } else {
    a.analyses = report.run("analyses", [&] {
      const std::vector<ScanParticle> sp = scan_particles(a);
      const bool with_contacts = a.contacts.has_value();
      const std::int64_t t = with_contacts ? a.contacts->primary_threshold() : 0;
      return scan_analyses(sp, with_contacts ? std::span<const Contact>(a.contacts->contacts) : std::span<const Contact>{},
                           with_contacts, t, p.segment.L_mm / a.segmentation.input.spacing.x_mm, p.analysis);
    });
    const ClusterAtCut& c = a.analyses->clusters.front();
    report.note("analyses", fmt::format("rigid cluster (top {:g} % by theta sum): {} of {} particles, <Z>_C = {:.2f}, "
                                        "<Z>_O = {:.2f}{}", c.q_percent, c.stats.n_cluster,
                                        c.stats.n_cluster + c.stats.n_other, c.stats.mean_z_cluster,
                                        c.stats.mean_z_other, a.contacts ? "" : " (no contacts: Z not measured)"));
  }
  return a;
}

}  // namespace

Analysis analyze(io::SlabReader& reader, const AnalyzeParams& p, RunReport& report) {
  p.validate();
  check_cubic(reader.info());
  check_segment_input(reader.info(), p.segment);
  const ReadCounterScope counted(report, reader);
  const auto held = hold_in_memory_if_it_fits(reader, p.segment, report);
  return analyze_scan(held ? *held : reader, p, report);
}

std::vector<ScanParticle> scan_particles(const Analysis& a) {
  std::vector<ScanParticle> out;
  out.reserve(a.particles.size());
  for (const ParticleResult& r : a.particles) {
    double theta = std::numeric_limits<double>::quiet_NaN();
    if (r.bends && std::none_of(r.bends->bend_sigma_deg.begin(), r.bends->bend_sigma_deg.end(),
                                [](double s) { return s >= kUnmeasuredSigmaDeg; }))
      theta = r.bends->theta_sum_deg;
    out.push_back({r.id, r.pose.centre_vox, theta});
  }
  return out;
}

std::string particles_csv(const Analysis& a) {
  std::string s = "id,x,y,z,r00,r01,r02,r10,r11,r12,r20,r21,r22,overlap";
  for (int q = 0; q < 12; ++q) s += fmt::format(",bend_{}", q);
  s += ",theta_sum,flags,radius_vox,core_voxels,label";
  for (int q = 0; q < 12; ++q) s += fmt::format(",bend_sigma_{}", q);
  s += ",contacts,wall_contacts,floor_contacts,centre_sd_vox,orientation_sd_deg,radius_sd_vox,d_vox,L_vox,d_sd_vox,L_sd_vox\n";
  // contact numbers at the primary threshold: particle–particle contacts (a neighbour touched by two arm pairs counts
  // twice, as in contacts.csv), wall and floor contacts
  std::vector<int> z(a.particles.size(), 0), z_wall(a.particles.size(), 0), z_floor(a.particles.size(), 0);
  if (a.contacts)
    for (const Contact* held : a.contacts->holding()) {
      const Contact& k = *held;
      if (k.id_b == kContactWall) {
        ++z_wall[static_cast<std::size_t>(k.id_a)];
      } else if (k.id_b == kContactFloor) {
        ++z_floor[static_cast<std::size_t>(k.id_a)];
      } else {
        ++z[static_cast<std::size_t>(k.id_a)];
        ++z[static_cast<std::size_t>(k.id_b)];
      }
    }
  for (const ParticleResult& r : a.particles) {
    const auto& c = r.pose.centre_vox;
    const auto& R = r.pose.R;
    s += fmt::format("{},{:.17g},{:.17g},{:.17g}", r.id, c.x(), c.y(), c.z());
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) s += fmt::format(",{:.17g}", R(i, j));
    s += fmt::format(",{:.6f}", r.overlap);
    if (r.bends) {
      for (double b : r.bends->bend_deg) s += fmt::format(",{:.6f}", b);
      s += fmt::format(",{:.6f}", r.bends->theta_sum_deg);
    } else {
      s += std::string(13, ',');
    }
    s += fmt::format(",{},{:.6f},{},{}", r.flags, r.radius_vox, r.candidate.voxels, r.candidate.label);
    if (r.bends)
      for (double b : r.bends->bend_sigma_deg) s += fmt::format(",{:.6f}", b);
    else
      s += std::string(12, ',');
    if (a.contacts)
      s += fmt::format(",{},{},{}", z[static_cast<std::size_t>(r.id)], z_wall[static_cast<std::size_t>(r.id)],
                       z_floor[static_cast<std::size_t>(r.id)]);
    else
      s += ",,,";
    const double f = a.pose_variance_factor, kDeg = 180.0 / 3.14159265358979323846;
    const double c_sd = std::sqrt(f * r.pose_cov.topLeftCorner<3, 3>().trace() / 3);
    const double w_sd = kDeg * std::sqrt(f * r.pose_cov.bottomRightCorner<3, 3>().trace() / 3);
    const double r_sd = std::sqrt(f * r.radius_var_vox2);
    const bool is_sphere = r.radius_vox > 0;
    s += std::isfinite(c_sd) ? fmt::format(",{:.6g}", c_sd) : std::string(",");
    s += !is_sphere && std::isfinite(w_sd) ? fmt::format(",{:.6g}", w_sd) : std::string(",");
    s += is_sphere && std::isfinite(r_sd) ? fmt::format(",{:.6g}", r_sd) : std::string(",");
    if (r.size.fitted) {  // a hexapod's fitted size, voxels
      const double x_mm = a.segmentation.input.spacing.x_mm;
      const double d_sd = std::sqrt(f * r.size.cov_mm2(0, 0)) / x_mm, L_sd = std::sqrt(f * r.size.cov_mm2(1, 1)) / x_mm;
      s += fmt::format(",{:.6f},{:.6f}", r.size.d_mm / x_mm, r.size.L_mm / x_mm);
      s += std::isfinite(d_sd) ? fmt::format(",{:.6g}", d_sd) : std::string(",");
      s += std::isfinite(L_sd) ? fmt::format(",{:.6g}\n", L_sd) : std::string(",\n");
    } else {
      s += ",,,,\n";
    }
  }
  return s;
}

std::string skeletons_csv(const Analysis& a) {
  std::string s = "id,x,y,z\n";
  for (const ParticleResult& r : a.particles)
    for (const Eigen::Vector3d& v : r.skeleton_vox)
      s += fmt::format("{},{:.0f},{:.0f},{:.0f}\n", r.id, v.x(), v.y(), v.z());
  return s;
}

}  // namespace ct
