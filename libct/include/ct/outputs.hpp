// The files of one analysed scan, as `ct analyze`, `ct demo` and `ct batch` write them into a folder:
//   particles.csv, particles.vtk                  always
//   contacts.csv, contacts.vtk                    when the contacts ran
//   clusters.csv, profile.csv                     when the analyses ran
//   skeletons.csv, skeletons.vtk                  on request (AnalyzeParams::skeletons; hexapods): every particle's
//                                                 Lee skeleton voxels (skeletons_csv: id,x,y,z) and the same as
//                                                 ParaView lines joining 26-adjacent voxels (skeletons_vtk)
//   slice_xy.png, slice_xz.png, slice_yz.png      when asked for (pictures_from): orthogonal slices through the
//                                                 volume centre with the fitted models, arms and contacts drawn
//                                                 (ct/slices.hpp; one more pass over the volume)
//   LABELS (write_labels, e.g. labels.h5)         on request: the segmentation's components (the eroded cores;
//                                                 particles.csv's `label` column names each particle's) as a label
//                                                 volume, streamed (write_label_volume)
//   results.h5                                    every table above in one HDF5 file (ct/io/hdf5_tables.hpp: a
//                                                 group per table, a dataset per column) and report.json's text as
//                                                 the root attribute "report_json"
//   report.json                                   what was read (input), the parameters, the segmentation, the tube,
//                                                 the arm fit range, the particle count, the contacts at each
//                                                 threshold, the analyses, the skeletons' voxel count (total and
//                                                 particles with one) and the run report (stages, wall time,
//                                                 memory), plus the caller's extra keys
// Each file is written to a temporary file and renamed (write_text_file); report.json last, so a folder with a
// report.json has all the others. The optional files of the list that this run does not write (contacts, analyses,
// skeletons, pictures) are removed from `dir` first, so a folder re-used with other options holds only this run's
// results (a label volume of an earlier run under another name is not known and stays).
#pragma once
#include <filesystem>

#include <nlohmann/json.hpp>

#include "ct/pipeline.hpp"

namespace ct {

// Every segmentation parameter (SegmentParams, the floor's options included) as one JSON object: report.json's
// "parameters" (to which write_scan_outputs adds the analysis's) and ct batch's resume record's "segment" are this
// one record. A non-finite number is written as its text ("nan", "inf").
nlohmann::json segment_parameters_json(const SegmentParams& p);
// What a segmentation found and with which parameters: "input", "parameters" (segment_parameters_json),
// "segmentation", "tube", "floor" (z_floor_vox: its top surface; null when none was found or looked for).
nlohmann::json segmentation_json(const Segmentation& s, const SegmentParams& p);

// Writes the files above into `dir` (which must exist) and returns report.json's content. `extra`'s keys are added
// at the top level of report.json (replacing any of the same name). ResourceError naming the file when one
// cannot be written.
// The components as a label volume file (.h5, .tif/.tiff, .raw; io::open_writer): uint16 when there are at most
// 65535 components, else uint32; 0 = background. Streamed in slabs of 16 slices (memory: one slab of labels), so a
// 1500³ scan needs 72 MB, not the whole volume. Written to a temporary file and renamed.
void write_label_volume(const std::filesystem::path& file, const RunLabels& labels);

// `write_labels`: a file name (in `dir`) for the label volume, empty for none.
// `pictures_from`: the volume the analysis read, to draw the slice pictures from (nullptr: no pictures; with it,
// make_slices' ParameterError / InputError too).
nlohmann::json write_scan_outputs(const std::filesystem::path& dir, const Analysis& an, const AnalyzeParams& p,
                                  const RunReport& report, const nlohmann::json& extra = nlohmann::json::object(),
                                  io::SlabReader* pictures_from = nullptr, const std::string& write_labels = {});

}  // namespace ct
