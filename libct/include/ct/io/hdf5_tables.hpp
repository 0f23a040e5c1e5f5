// Every table of a result in one HDF5 file (issue 6, "Outputs per scan: one HDF5 file with every table").
//
// Each table is given as the CSV text libct writes (a header line of column names, then rows; no quoting — libct's
// cells never hold a comma) and becomes a group "/<name>" holding one 1-D dataset per column, in column order, named
// after the column, and the group attribute "columns" (the header line, for the order). A column's type is fixed by
// the table, not by its cells, so every file of a series has the same types: the columns named in `string_columns`
// are variable-length UTF-8 strings (cells as written), every other column float64 (integers exact up to 2^53; empty
// cells and "nan" → NaN, "inf"/"-inf" → ±∞; any other non-number is an InputError naming the table, column and
// row). Rows with fewer cells than the header are padded with empty cells (empty lines are skipped); more cells,
// or a table without a header line, is an InputError naming the table.
// Table names (letters, digits, '_') and column names (no '/', not empty) must be unique: all of this is checked
// before the file is created.
// `attributes`: string attributes of the root group (e.g. "report_json" = report.json's text).
// Written to a temporary file renamed into place (io::AtomicFile, with the disk-space reservation of hdf5.hpp), no
// object time stamps (the same tables give the same bytes). Read back with h5py: f["particles"]["x"][...].
#pragma once
#include <filesystem>
#include <span>
#include <string>
#include <utility>
#include <vector>

namespace ct::io {

struct NamedTable {
  std::string name;  // group name: letters, digits, '_' (ParameterError otherwise)
  std::string csv;
  std::vector<std::string> string_columns = {};  // the text columns; the others are numbers
};

// ResourceError naming the file when it cannot be created, reserved or written.
void write_tables_hdf5(const std::filesystem::path& file, std::span<const NamedTable> tables,
                       std::span<const std::pair<std::string, std::string>> attributes = {});

}  // namespace ct::io
