#include "ct/batch.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <chrono>
#include <cmath>
#include <fstream>
#include <map>

#include <fmt/core.h>

#include "ct/error.hpp"
#include "ct/io/tiff.hpp"
#include "ct/outputs.hpp"
#include "ct/tables.hpp"

namespace ct {

namespace fs = std::filesystem;

namespace {

std::string lower_extension(const fs::path& p) {
  std::string e = p.extension().string();
  for (auto& c : e) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return e;
}

bool is_volume_file(const fs::path& p) {
  const std::string e = lower_extension(p);
  return e == ".raw" || e == ".tif" || e == ".tiff" || e == ".h5" || e == ".hdf5" || e == ".vol";
}

bool hidden(const fs::path& p) {
  const std::string n = p.filename().string();
  return n.empty() || n[0] == '.';
}

// Thrown by the stage hook when the batch is asked to stop.
struct Stopped : std::runtime_error {
  Stopped() : std::runtime_error("interrupted") {}
};

// "30 candidates …", "30 particles, …": the leading count of a stage's note, when it counts particles.
std::optional<std::int64_t> particles_in_note(const std::string& note) {
  std::int64_t n = 0;
  const auto [end, ec] = std::from_chars(note.data(), note.data() + note.size(), n);
  if (ec != std::errc{}) return std::nullopt;
  const std::string_view rest(end, note.data() + note.size() - end);
  if (rest.starts_with(" candidates") || rest.starts_with(" particles")) return n;
  return std::nullopt;
}

void remove_folder(const fs::path& dir) {
  std::error_code ec;
  fs::remove_all(dir, ec);
  if (ec) throw ResourceError(fmt::format("cannot remove '{}': {}", dir.string(), ec.message()));
}

void rename_folder(const fs::path& from, const fs::path& to) {
  std::error_code ec;
  fs::rename(from, to, ec);
  if (ec) throw ResourceError(fmt::format("cannot rename '{}' to '{}': {}", from.string(), to.string(), ec.message()));
}

// report.json of a complete output folder, or nothing (no folder, no report.json, not JSON).
std::optional<nlohmann::json> read_report(const fs::path& dir) {
  std::ifstream in(dir / "report.json");
  if (!in) return std::nullopt;
  try {
    return nlohmann::json::parse(in);
  } catch (const std::exception&) {
    return std::nullopt;
  }
}

// The counts of a report.json into the entry.
void take_counts(const nlohmann::json& j, BatchEntry& e) {
  if (j.contains("particles") && j["particles"].is_number()) e.particles = j["particles"].get<std::int64_t>();
  if (!j.contains("contacts") || !j["contacts"].is_object()) return;
  const auto& c = j["contacts"];
  for (const auto& t : c.value("thresholds", nlohmann::json::array()))
    if (t.value("name", "") == c.value("primary", "")) {
      e.contacts = t.value("contacts", std::int64_t{0});
      e.wall_contacts = t.value("wall_contacts", std::int64_t{0});
      e.floor_contacts = t.value("floor_contacts", std::int64_t{0});
    }
}

}  // namespace

bool is_tiff_slice_folder(const fs::path& folder) {
  std::error_code ec;
  if (!fs::is_directory(folder, ec)) return false;
  std::vector<fs::path> tiffs;
  try {
    tiffs = io::list_tiff_slices(folder);
  } catch (const InputError&) {
    return false;  // no .tif/.tiff in it
  }
  try {
    return io::open_volume(tiffs.front())->info().shape.nz == 1;
  } catch (const Error&) {
    return false;  // a broken first file: expanded, and it fails as a scan of its own
  }
}

std::string scan_stem(const fs::path& scan) {
  fs::path p = scan;
  if (p.filename().empty()) p = p.parent_path();  // "dir/"
  std::error_code ec;
  return fs::is_directory(p, ec) ? p.filename().string() : p.stem().string();
}

std::vector<fs::path> expand_scans(std::span<const fs::path> args) {
  std::vector<fs::path> scans;
  for (const fs::path& a : args) {
    std::error_code ec;
    if (!fs::exists(a, ec)) throw InputError(fmt::format("'{}' does not exist", a.string()));
    if (!fs::is_directory(a, ec) || is_tiff_slice_folder(a)) {
      scans.push_back(a);
      continue;
    }
    std::vector<fs::path> found;
    for (const auto& e : fs::directory_iterator(a, ec)) {
      if (hidden(e.path())) continue;
      if (e.is_directory(ec) ? is_tiff_slice_folder(e.path()) : is_volume_file(e.path())) found.push_back(e.path());
    }
    if (ec) throw InputError(fmt::format("cannot list the folder '{}': {}", a.string(), ec.message()));
    if (found.empty())
      throw InputError(fmt::format("the folder '{}' holds no scan (.raw, .tif, .tiff, .h5, .hdf5, .vol or a folder "
                                   "of TIFF slices)",
                                   a.string()));
    std::sort(found.begin(), found.end(), [](const fs::path& x, const fs::path& y) {
      return io::natural_less(x.filename().string(), y.filename().string());
    });
    scans.insert(scans.end(), found.begin(), found.end());
  }
  std::map<std::string, fs::path> by_stem;
  for (const fs::path& s : scans) {
    const auto [it, fresh] = by_stem.emplace(scan_stem(s), s);
    if (!fresh)
      throw InputError(fmt::format("'{}' and '{}' would both be written to the output folder '{}'",
                                   it->second.string(), s.string(), it->first));
  }
  return scans;
}

nlohmann::json analyze_parameters_json(const AnalyzeParams& p, const io::OpenOptions& o) {
  const auto opt = [](const auto& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); };
  const auto num = [](double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(fmt::format("{}", v)); };
  nlohmann::json j;
  j["segment"] = segment_parameters_json(p.segment);
  j["multi_volume_ratio"] = num(p.multi_volume_ratio);
  j["split"] = p.split;
  j["psf_sigma_vox"] = num(p.match.psf_sigma_vox);
  j["bends"] = p.bends;
  j["arm_points"] = std::string(arm_points_name(p.arm_points));
  j["particle_size"] = std::string(particle_size_name(p.particle_size));
  j["size_spread_ratio"] = num(p.size_spread_ratio);
  j["reseed_multi_pieces"] = p.reseed_multi_pieces;
  j["fragmented_core_fraction"] = num(p.fragmented_core_fraction);
  j["polydisperse_erosion_fraction"] = num(p.polydisperse_erosion_fraction);
  j["polydisperse_p10_ratio"] = num(p.polydisperse_p10_ratio);
  j["refine_with_neighbours"] = p.refine_with_neighbours;
  j["sphere_passes"] = p.sphere_passes;
  j["missed_spheres"] = p.missed_spheres;
  j["skeleton_preserve_thin"] = p.skeleton.preserve_thin;
  j["skeletons"] = p.skeletons;
  j["contacts"] = p.contacts;
  j["contact_box_d"] = num(p.contact.local.box_d);
  j["contact_fraction"] = num(p.contact_fraction);
  j["contact_max_model_gap_vox"] = num(p.contact.max_model_gap_vox);
  j["contact_model_gap_sigmas"] = num(p.contact.model_gap_sigmas);
  j["contact_model_gap_bias_vox"] = num(p.contact.model_gap_bias_vox);
  j["analyses"] = p.analyses;
  j["edge_width"] = p.edge_width;
  j["shear_plane_z_vox"] = opt(p.analysis.shear_plane_z_vox);
  j["open"] = {{"format", o.format == io::Format::automatic ? "auto" : std::string(io::format_name(o.format))},
               {"shape_zyx", o.shape ? nlohmann::json{o.shape->nz, o.shape->ny, o.shape->nx} : nlohmann::json()},
               {"dtype", o.dtype ? nlohmann::json(std::string(dtype_name(*o.dtype))) : nlohmann::json()},
               {"byte_order", o.byte_order == io::ByteOrder::big ? "big" : "little"},
               {"header_bytes", o.header_bytes},
               {"voxel_mm_zyx", o.spacing ? nlohmann::json{o.spacing->z_mm, o.spacing->y_mm, o.spacing->x_mm}
                                          : nlohmann::json()},
               {"dataset", o.dataset}};
  return j;
}

std::string parameters_hash(const nlohmann::json& record) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : record.dump()) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return fmt::format("{:016x}", h);
}

std::size_t BatchResult::count(std::string_view status) const {
  return static_cast<std::size_t>(
      std::count_if(scans.begin(), scans.end(), [&](const BatchEntry& e) { return e.status == status; }));
}

std::string BatchResult::status() const {
  if (interrupted) return "interrupted";
  return count("failed") > 0 ? "failed" : "done";
}

nlohmann::json batch_entry_json(const BatchEntry& e) {
  const auto opt = [](const auto& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); };
  return {{"scan", e.scan.string()},
          {"name", e.name},
          {"status", e.status},
          {"error", e.error},
          {"note", e.note},
          {"particles", opt(e.particles)},
          {"contacts", opt(e.contacts)},
          {"wall_contacts", opt(e.wall_contacts)},
          {"floor_contacts", opt(e.floor_contacts)},
          {"wall_s", e.wall_s}};
}

nlohmann::json batch_json(const BatchResult& r, const nlohmann::json& parameters) {
  nlohmann::json scans = nlohmann::json::array();
  for (const BatchEntry& e : r.scans) scans.push_back(batch_entry_json(e));
  nlohmann::json counts;
  for (const char* s : {"done", "skipped", "failed", "interrupted", "pending"}) counts[s] = r.count(s);
  return {{"libct_version", version()}, {"status", r.status()},     {"counts", counts},
          {"wall_s", r.wall_s},         {"parameters", parameters}, {"parameters_hash", parameters_hash(parameters)},
          {"scans", scans}};
}

BatchResult batch_result_from_json(const nlohmann::json& j) {
  const auto need = [](const nlohmann::json& o, const char* key, bool (nlohmann::json::*is)() const noexcept,
                       const char* what) -> const nlohmann::json& {
    if (!o.is_object() || !o.contains(key) || !(o[key].*is)())
      throw InputError(fmt::format("batch record: '{}' missing or not {}", key, what));
    return o[key];
  };
  const auto count = [](const nlohmann::json& v) {
    return v.is_null() ? std::optional<std::int64_t>{} : std::optional<std::int64_t>{v.get<std::int64_t>()};
  };
  BatchResult r;
  r.interrupted = need(j, "status", &nlohmann::json::is_string, "a string").get<std::string>() == "interrupted";
  r.wall_s = need(j, "wall_s", &nlohmann::json::is_number, "a number").get<double>();
  for (const auto& o : need(j, "scans", &nlohmann::json::is_array, "an array")) {
    BatchEntry e;
    e.scan = need(o, "scan", &nlohmann::json::is_string, "a string").get<std::string>();
    e.name = need(o, "name", &nlohmann::json::is_string, "a string").get<std::string>();
    e.status = need(o, "status", &nlohmann::json::is_string, "a string").get<std::string>();
    e.error = need(o, "error", &nlohmann::json::is_string, "a string").get<std::string>();
    e.note = need(o, "note", &nlohmann::json::is_string, "a string").get<std::string>();
    for (auto [key, field] : {std::pair{"particles", &e.particles}, std::pair{"contacts", &e.contacts},
                              std::pair{"wall_contacts", &e.wall_contacts},
                              std::pair{"floor_contacts", &e.floor_contacts}}) {
      if (!o.contains(key) || !(o[key].is_null() || o[key].is_number_integer()))
        throw InputError(fmt::format("batch record: '{}' missing or not an integer or null", key));
      *field = count(o[key]);
    }
    e.wall_s = need(o, "wall_s", &nlohmann::json::is_number, "a number").get<double>();
    r.scans.push_back(std::move(e));
  }
  return r;
}

BatchResult merge_batch_parts(std::span<const BatchResult> parts) {
  if (parts.empty()) throw InputError("merge_batch_parts: no part");
  BatchResult r;
  for (const BatchResult& part : parts) {
    if (part.scans.size() != parts[0].scans.size())
      throw InputError(fmt::format("the batch's processes list different scans ({} and {})", parts[0].scans.size(),
                                   part.scans.size()));
    r.interrupted = r.interrupted || part.interrupted;
    r.wall_s = std::max(r.wall_s, part.wall_s);
  }
  for (std::size_t k = 0; k < parts[0].scans.size(); ++k) {
    const BatchEntry& e = parts[k % parts.size()].scans[k];
    for (const BatchResult& part : parts)
      if (part.scans[k].scan != e.scan)
        throw InputError(fmt::format("the batch's processes list different scans: '{}' and '{}' at position {}",
                                     e.scan.string(), part.scans[k].scan.string(), k + 1));
    r.scans.push_back(e);
  }
  return r;
}

void write_batch_json(const fs::path& out, const BatchResult& r, const nlohmann::json& parameters,
                      const nlohmann::json& extra) {
  nlohmann::json j = batch_json(r, parameters);
  for (const auto& [k, v] : extra.items()) j[k] = v;
  write_text_file(out / "batch.json", j.dump(2) + "\n");
}

nlohmann::json batch_parameters_json(const AnalyzeParams& p, const io::OpenOptions& open, const BatchOptions& options) {
  nlohmann::json params = analyze_parameters_json(p, open);
  params["pictures"] = options.pictures;
  params["write_labels"] = options.write_labels;
  return params;
}

std::string batch_table(const BatchResult& r) {
  const auto num = [](const std::optional<std::int64_t>& v) { return v ? std::to_string(*v) : std::string("-"); };
  std::string s = fmt::format("{:<24} {:<12} {:>9} {:>9} {:>9}  {}\n", "scan", "status", "particles", "contacts",
                              "wall [s]", "error / note");
  for (const BatchEntry& e : r.scans)
    s += fmt::format("{:<24} {:<12} {:>9} {:>9} {:>9.1f}  {}\n", e.name, e.status, num(e.particles), num(e.contacts),
                     e.wall_s, e.error.empty() ? e.note : e.error);
  s += fmt::format("{} scans: {} done, {} skipped, {} failed{}; {:.1f} s\n", r.scans.size(), r.count("done"),
                   r.count("skipped"), r.count("failed"),
                   r.interrupted ? fmt::format(", interrupted ({} not reached)", r.count("pending")) : "", r.wall_s);
  return s;
}

namespace {

// What an output was made from, so that a re-run does not take another scan of the same name (or a scan rewritten
// since) for done: the scan's canonical path, its size and modification time (a TIFF-slice folder: its files' total
// size, count and latest time), and the libct version.
nlohmann::json source_record(const fs::path& scan) {
  std::error_code ec;
  const fs::path canon = fs::weakly_canonical(scan, ec);
  std::uintmax_t bytes = 0, files = 0;
  std::int64_t mtime_ns = 0;
  const auto take = [&](const fs::path& f) {
    std::error_code e2;
    const auto sz = fs::file_size(f, e2);
    if (!e2) bytes += sz;
    const auto t = fs::last_write_time(f, e2);
    if (!e2)
      mtime_ns = std::max<std::int64_t>(
          mtime_ns, std::chrono::duration_cast<std::chrono::nanoseconds>(t.time_since_epoch()).count());
    ++files;
  };
  if (fs::is_directory(scan, ec)) {
    for (const auto& e : fs::directory_iterator(scan, ec))
      if (e.is_regular_file()) take(e.path());
  } else {
    take(scan);
  }
  return {{"path", (ec ? scan : canon).string()}, {"bytes", bytes}, {"files", files}, {"mtime_ns", mtime_ns},
          {"libct_version", version()}};
}

}  // namespace

BatchResult run_batch(std::span<const fs::path> scans, const fs::path& out, const AnalyzeParams& p,
                      const io::OpenOptions& open, const BatchOptions& options) {
  using clock = std::chrono::steady_clock;
  const auto t_batch = clock::now();
  const auto since = [](clock::time_point t) { return std::chrono::duration<double>(clock::now() - t).count(); };
  p.validate();
  const BatchShare& share = options.share;
  if (share.ranks < 1 || share.rank < 0 || share.rank >= share.ranks)
    throw ParameterError(fmt::format("batch share: rank {} of {} (expected 0 <= rank < ranks)", share.rank, share.ranks));
  const nlohmann::json params = batch_parameters_json(p, open, options);
  const std::string hash = parameters_hash(params);
  {
    make_output_dir(out);
    // the left-overs this process may clean: its own scans', and (rank 0) those of names no scan of the batch has
    std::map<std::string, bool> mine;
    for (std::size_t k = 0; k < scans.size(); ++k) mine[scan_stem(scans[k])] = share.owns(k);
    const auto may_clean = [&](const std::string& name) {
      const auto it = mine.find(name);
      return it == mine.end() ? share.rank == 0 : it->second;
    };
    std::error_code ec;
    // shared: batch.json is written once, at the end, by rank 0; an earlier run's must not stand for this one
    if (share.ranks > 1 && share.rank == 0) fs::remove(out / "batch.json", ec);
    std::vector<fs::path> left;  // what an interrupted run left
    for (const auto& e : fs::directory_iterator(out, ec)) {
      const std::string n = e.path().filename().string();
      if (n.size() > 1 && n[0] == '.' && (n.ends_with(".partial") || n.ends_with(".old")) &&
          may_clean(n.substr(1, n.size() - (n.ends_with(".old") ? 5 : 9))))
        left.push_back(e.path());
    }
    for (const fs::path& f : left) {
      const std::string n = f.filename().string();
      // a run that died between its two renames left the only complete copy in .<name>.old: put it back
      const fs::path back = out / n.substr(1, n.size() - 5);
      if (n.ends_with(".old") && !fs::exists(back, ec)) {
        fs::rename(f, back, ec);
        if (!ec) continue;
      }
      remove_folder(f);
    }
  }
  const auto stopping = [&] { return options.stop && options.stop->load(); };

  BatchResult r;
  std::vector<bool> to_run;
  for (const fs::path& s : scans) {
    BatchEntry e;
    e.scan = s;
    e.name = scan_stem(s);
    if (!share.owns(r.scans.size())) {
      e.status = "elsewhere";
      to_run.push_back(false);
      r.scans.push_back(std::move(e));
      continue;
    }
    const auto old = read_report(out / e.name);
    bool run = true;
    if (options.force) {
      e.note = old ? "--force: analysed again" : "";
    } else if (old && old->contains("batch") && (*old)["batch"].value("parameters", nlohmann::json()) == params &&
               (*old)["batch"].value("source", nlohmann::json()) == source_record(s)) {
      run = false;
      e.note = "complete with the same parameters";
      take_counts(*old, e);
      e.wall_s = (*old)["batch"].value("wall_s", 0.0);
    } else if (old && !old->contains("batch")) {
      e.note = "analysed again: the existing output has no recorded parameters (not made by ct batch)";
    } else if (old && (*old)["batch"].value("parameters", nlohmann::json()) == params) {
      e.note = "analysed again: the existing output was made from another scan file (or an older one, or another "
               "libct version)";
    } else if (old) {
      e.note = "analysed again: the existing output was made with other parameters";
    } else if (fs::exists(out / e.name)) {
      e.note = "analysed again: the existing folder has no report.json";
    }
    to_run.push_back(run);
    r.scans.push_back(std::move(e));
  }
  const auto write_json = [&] {
    if (share.ranks == 1) write_batch_json(out, r, params, options.extra);
  };

  double analysed_s = 0;  // wall time of the scans analysed completely in this run
  std::size_t analysed = 0;
  const std::size_t n = scans.size();
  for (std::size_t k = 0; k < n; ++k) {
    BatchEntry& e = r.scans[k];
    BatchProgress ev;
    ev.index = k;
    ev.count = n;
    ev.name = e.name;
    const auto t_scan = clock::now();
    const auto emit = [&](BatchProgress::Event what) {
      if (!options.progress) return;
      ev.event = what;
      ev.scan_elapsed_s = since(t_scan);
      ev.batch_elapsed_s = since(t_batch);
      ev.eta_s.reset();
      if (analysed > 0) {
        const auto left = static_cast<double>(std::count(to_run.begin() + static_cast<std::ptrdiff_t>(k), to_run.end(), true));
        ev.eta_s = std::max(0.0, analysed_s / double(analysed) * left - (to_run[k] ? ev.scan_elapsed_s : 0.0));
      }
      options.progress(ev);
    };
    if (e.status == "elsewhere") continue;
    if (stopping()) {
      r.interrupted = true;
      break;
    }
    if (!to_run[k]) {
      e.status = "skipped";
      ev.status = e.status;
      ev.particles = e.particles;
      emit(BatchProgress::Event::scan_finished);
      continue;
    }
    emit(BatchProgress::Event::scan_started);
    const fs::path partial = out / ("." + e.name + ".partial"), final_dir = out / e.name;
    try {
      remove_folder(partial);
      fs::create_directories(partial);
      auto reader = io::open_volume(e.scan, open);
      RunReport report;
      report.set_stage_hook([&](const StageRecord& st, bool finished) {
        if (finished) {
          if (const auto c = particles_in_note(st.note)) ev.particles = c;
        } else if (stopping()) {
          throw Stopped();
        }
        ev.stage = st.name;
        emit(finished ? BatchProgress::Event::stage_finished : BatchProgress::Event::stage_started);
      });
      const Analysis an = analyze(*reader, p, report);
      const nlohmann::json batch_record = {{"scan", e.scan.string()},
                                           {"source", source_record(e.scan)},
                                           {"parameters", params},
                                           {"parameters_hash", hash},
                                           {"wall_s", since(t_scan)}};
      const nlohmann::json j = write_scan_outputs(partial, an, p, report, nlohmann::json{{"batch", batch_record}},
                                                 options.pictures ? reader.get() : nullptr, options.write_labels);
      // complete: into place (an older output, made with other parameters or --force, replaced only now)
      std::error_code ec;
      if (fs::exists(final_dir, ec)) {
        const fs::path old = out / ("." + e.name + ".old");
        rename_folder(final_dir, old);
        rename_folder(partial, final_dir);
        remove_folder(old);
      } else {
        rename_folder(partial, final_dir);
      }
      e.status = "done";
      take_counts(j, e);
    } catch (const Stopped&) {
      e.status = "interrupted";
      r.interrupted = true;
    } catch (const std::exception& ex) {
      e.status = "failed";
      e.error = ex.what();
    }
    if (e.status != "done") {
      std::error_code ec;
      fs::remove_all(partial, ec);
    }
    e.wall_s = since(t_scan);
    if (e.status == "done") {  // the ETA from complete analyses (a failed scan often fails at once)
      analysed_s += e.wall_s;
      ++analysed;
    }
    ev.status = e.status;
    ev.error = e.error;
    ev.particles = e.particles ? e.particles : ev.particles;
    emit(BatchProgress::Event::scan_finished);
    r.wall_s = since(t_batch);
    write_json();
    if (r.interrupted) break;
  }
  r.wall_s = since(t_batch);
  write_json();
  return r;
}

}  // namespace ct
