// A batch of scans analysed one after another into one output folder (`ct batch`), each scan as `ct analyze` does
// it (pipeline.hpp) with its files written by write_scan_outputs (outputs.hpp) into OUT/<stem>/.
//
// Complete or absent: a scan is written into OUT/.<stem>.partial and renamed to OUT/<stem> once every file is there,
// so a final folder with its report.json is complete. Its report.json also holds "batch": the scan, the parameters
// (analyze_parameters_json, with the pictures / labels asked for) and their hash, and the source (the scan's
// canonical path, size, modification time, libct version), against which a later run decides whether the scan is
// complete (same parameters, same source: skipped) or not (analysed again, the old folder replaced only once the
// new one is complete). `force` analyses every scan again. Left-over .partial folders of an interrupted run are
// removed at the start; a .<stem>.old left without its <stem> (a run that died between its two renames) is renamed
// back, otherwise removed.
// Failure isolation: a scan that throws (a truncated file, a bad shape, no voxel size, …) is recorded with its
// message, its .partial removed, and the batch goes on. OUT/batch.json lists every scan and is rewritten after each.
// Stopping: when *stop becomes true the batch stops at the next stage boundary (through RunReport's stage hook) or
// scan boundary, removes the current .partial and records the batch as "interrupted".
// Shared between processes (BatchShare; `mpirun -n N ct batch`): process `rank` of `ranks` analyses the scans k with
// k mod ranks == rank (round robin over the expanded list, the same on every process), cleans the left-overs of its
// own scans only (rank 0 also those of names no scan of the batch has, and an earlier run's batch.json, so that a
// killed shared run leaves none that describes another run), and writes no batch.json: the caller gathers
// the parts (batch_json → batch_result_from_json), merges them (merge_batch_parts) and writes the one batch.json
// (write_batch_json). Every scan's output folder is written by one process only, so the processes never touch the
// same file.
#pragma once
#include <atomic>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "ct/io/reader.hpp"
#include "ct/pipeline.hpp"

namespace ct {

// The scans named by `args`: a file as it is; a folder of TIFF slices (its first .tif/.tiff file in natural order
// is a single page) as one scan; any other folder expanded to the volume files (.raw, .tif, .tiff, .h5, .hdf5,
// .vol, case-insensitive; not hidden) and TIFF-slice folders in it, in natural order of their names (scan2 before
// scan10); arguments keep their order.
// InputError naming the path when it does not exist or a folder holds no scan; InputError naming both when two
// scans have the same stem (they would write the same output folder).
std::vector<std::filesystem::path> expand_scans(std::span<const std::filesystem::path> args);
// True for a folder whose first .tif/.tiff file (natural order) opens as a single-page volume; false for anything
// else, including a first file that cannot be opened (never throws a ct::Error).
bool is_tiff_slice_folder(const std::filesystem::path& folder);
// The output folder's name of a scan: the file name without its last extension, or the folder's name (a trailing
// '/' ignored).
std::string scan_stem(const std::filesystem::path& scan);

// Every parameter of the analysis of one scan (AnalyzeParams and the opening options), as recorded in report.json
// and compared on resume.
nlohmann::json analyze_parameters_json(const AnalyzeParams& p, const io::OpenOptions& open);
// FNV-1a 64 of the record's compact dump, 16 hex digits.
std::string parameters_hash(const nlohmann::json& record);

struct BatchProgress {
  enum class Event { scan_started, stage_started, stage_finished, scan_finished };
  Event event = Event::scan_started;
  std::size_t index = 0, count = 0;       // this scan (0-based) of how many
  std::string name;                       // its stem
  std::string stage;                      // stage events: the stage
  std::string status;                     // scan_finished: done, skipped, failed, interrupted
  std::string error;                      // failed: the message
  std::optional<std::int64_t> particles;  // once a stage has said how many
  double scan_elapsed_s = 0, batch_elapsed_s = 0;
  std::optional<double> eta_s;            // the batch's remaining time, from the mean of the scans done so far
};

struct BatchShare {
  int rank = 0, ranks = 1;  // this process and how many share the batch
  bool owns(std::size_t scan_index) const { return static_cast<int>(scan_index % static_cast<std::size_t>(ranks)) == rank; }
};

struct BatchOptions {
  bool force = false;                                    // analyse complete scans again
  bool pictures = false;                                 // also the slice pictures (write_scan_outputs)
  std::string write_labels;                              // also the label volume, this file name in each folder
  const std::atomic<bool>* stop = nullptr;               // set (e.g. by a signal handler) to stop the batch
  std::function<void(const BatchProgress&)> progress;    // optional
  nlohmann::json extra = nlohmann::json::object();       // added to batch.json (e.g. the command line)
  BatchShare share;                                      // ranks > 1: this process's share (see the top)
};

struct BatchEntry {
  std::filesystem::path scan;
  std::string name;                       // stem = output folder name
  std::string status = "pending";         // done, skipped, failed, interrupted, pending (not reached); "elsewhere"
                                          // in a shared batch's part: another process's scan
  std::string error;                      // failed: the message
  std::string note;                       // why it was (not) analysed again
  std::optional<std::int64_t> particles, contacts, wall_contacts, floor_contacts;  // at the primary threshold
  double wall_s = 0;
};

struct BatchResult {
  std::vector<BatchEntry> scans;
  bool interrupted = false;
  double wall_s = 0;
  std::size_t count(std::string_view status) const;
  std::string status() const;  // "interrupted", "failed" (some scan failed), "done"
};

// Runs the batch (see the top of this file) and writes OUT/batch.json (not when shared: options.share.ranks > 1).
// ParameterError from p.validate() or a bad share, ResourceError when OUT cannot be created or written; a scan's own
// errors are recorded, not thrown.
BatchResult run_batch(std::span<const std::filesystem::path> scans, const std::filesystem::path& out,
                      const AnalyzeParams& p, const io::OpenOptions& open, const BatchOptions& options = {});

// What a batch records as its parameters (batch.json's and each scan's report.json "batch"): analyze_parameters_json
// plus the pictures and label file asked for (a re-run asking for them analyses again).
nlohmann::json batch_parameters_json(const AnalyzeParams& p, const io::OpenOptions& open, const BatchOptions& options);

// batch.json's content: libct_version, status, counts per status, wall_s, `parameters` and parameters_hash, and
// one object per scan (batch_entry_json).
nlohmann::json batch_json(const BatchResult& r, const nlohmann::json& parameters);
// One scan's object: scan, name, status, error, note, particles, contacts, wall_contacts, floor_contacts (null when
// unknown), wall_s.
nlohmann::json batch_entry_json(const BatchEntry& e);
// The inverse of batch_json for the scans, interrupted (status "interrupted") and wall_s: how a shared batch's parts
// travel to rank 0. InputError naming the key when one is missing or of the wrong type.
BatchResult batch_result_from_json(const nlohmann::json& j);
// The parts of a shared batch (parts[r] from rank r, each listing every scan) as one result: scan k from part
// k mod parts.size(); interrupted if any part was; wall_s the longest. InputError when the parts do not list the
// same scans.
BatchResult merge_batch_parts(std::span<const BatchResult> parts);
// OUT/batch.json: batch_json with `extra`'s keys added, written atomically.
void write_batch_json(const std::filesystem::path& out, const BatchResult& r, const nlohmann::json& parameters,
                      const nlohmann::json& extra = nlohmann::json::object());
// One row per scan: name, status, particles, contacts, wall time, error or note.
std::string batch_table(const BatchResult& r);

}  // namespace ct
