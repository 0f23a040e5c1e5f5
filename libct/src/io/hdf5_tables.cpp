// Tables → one HDF5 file; conventions in ct/io/hdf5_tables.hpp.
#include "ct/io/hdf5_tables.hpp"

#include <fmt/core.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <set>
#include <sstream>

#include "ct/error.hpp"
#include "ct/io/atomic_file.hpp"
#include "hdf5_util.hpp"

namespace ct::io {

namespace fs = std::filesystem;
using namespace hdf5_detail;

namespace {

struct Column {
  std::string name;
  std::vector<std::string> cells;
};

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> c;
  std::string cell;
  std::istringstream l(line);
  while (std::getline(l, cell, ',')) c.push_back(cell);
  if (!line.empty() && line.back() == ',') c.emplace_back();
  if (line.empty()) c.emplace_back();
  return c;
}

std::vector<Column> parse(const NamedTable& t) {
  std::istringstream in(t.csv);
  std::string line;
  if (!std::getline(in, line) || line.empty())
    throw InputError(fmt::format("table '{}' has no header line", t.name));
  std::vector<Column> cols;
  for (std::string& n : split(line)) cols.push_back({std::move(n), {}});
  for (std::size_t no = 2; std::getline(in, line); ++no) {
    if (line.empty()) continue;
    std::vector<std::string> c = split(line);
    if (c.size() > cols.size())
      throw InputError(fmt::format("table '{}' line {}: {} cells for {} columns", t.name, no, c.size(), cols.size()));
    c.resize(cols.size());
    for (std::size_t k = 0; k < cols.size(); ++k) cols[k].cells.push_back(std::move(c[k]));
  }
  return cols;
}

bool as_double(const std::string& s, double& v) {
  if (s.empty() || s == "nan" || s == "NaN") {
    v = std::numeric_limits<double>::quiet_NaN();
    return true;
  }
  char* end = nullptr;
  v = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

void check(herr_t r, const std::string& what, const fs::path& file) {
  if (r < 0) throw ResourceError(fmt::format("cannot write {} in '{}'{}", what, file.string(), hdf5_says()));
}

void write_string_attribute(hid_t obj, const std::string& name, const std::string& value, const fs::path& file) {
  Id type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), value.empty() ? 1 : value.size());
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  Id space(H5Screate(H5S_SCALAR), H5Sclose);
  Id a(H5Acreate2(obj, name.c_str(), type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (!a) check(-1, "attribute " + name, file);
  check(H5Awrite(a.get(), type.get(), value.empty() ? "" : value.data()), "attribute " + name, file);
}

void write_column(hid_t group, hid_t dcpl, const Column& c, bool text, const std::string& where,
                  const fs::path& file) {
  const hsize_t n = c.cells.size();
  Id space(H5Screate_simple(1, &n, nullptr), H5Sclose);
  const std::string what = "column " + where + "/" + c.name;
  Id d;
  if (!text) {
    std::vector<double> dv(n);
    for (hsize_t k = 0; k < n; ++k) as_double(c.cells[k], dv[k]);  // checked before the file was created
    d = Id(H5Dcreate2(group, c.name.c_str(), H5T_IEEE_F64LE, space.get(), H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose);
    if (!d) check(-1, what, file);
    check(H5Dwrite(d.get(), H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, dv.data()), what, file);
    return;
  }
  Id type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type.get(), H5T_VARIABLE);
  H5Tset_cset(type.get(), H5T_CSET_UTF8);
  d = Id(H5Dcreate2(group, c.name.c_str(), type.get(), space.get(), H5P_DEFAULT, dcpl, H5P_DEFAULT), H5Dclose);
  if (!d) check(-1, what, file);
  std::vector<const char*> p(n);
  for (hsize_t k = 0; k < n; ++k) p[k] = c.cells[k].c_str();
  check(H5Dwrite(d.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, p.data()), what, file);
}

bool is_text(const NamedTable& t, const std::string& column) {
  return std::find(t.string_columns.begin(), t.string_columns.end(), column) != t.string_columns.end();
}

bool valid_name(const std::string& s) {
  if (s.empty()) return false;
  for (char ch : s)
    if (!(std::isalnum(static_cast<unsigned char>(ch)) || ch == '_')) return false;
  return true;
}

}  // namespace

void write_tables_hdf5(const fs::path& file, std::span<const NamedTable> tables,
                       std::span<const std::pair<std::string, std::string>> attributes) {
  std::vector<std::vector<Column>> parsed;
  std::uint64_t bytes = 0;
  std::set<std::string> names;
  for (const NamedTable& t : tables) {
    if (!valid_name(t.name))
      throw ParameterError(fmt::format("table name '{}': letters, digits and '_' only", t.name));
    if (!names.insert(t.name).second) throw ParameterError(fmt::format("table name '{}' given twice", t.name));
    parsed.push_back(parse(t));
    std::set<std::string> cols;
    for (const Column& c : parsed.back()) {
      if (c.name.empty() || c.name.find('/') != std::string::npos || c.name == ".")
        throw InputError(fmt::format("table '{}': column name '{}' cannot name a dataset", t.name, c.name));
      if (!cols.insert(c.name).second) throw InputError(fmt::format("table '{}': column '{}' twice", t.name, c.name));
      if (is_text(t, c.name)) continue;
      double v;
      for (std::size_t r = 0; r < c.cells.size(); ++r)
        if (!as_double(c.cells[r], v))
          throw InputError(fmt::format("table '{}' column '{}' row {}: '{}' is not a number", t.name, c.name, r + 1,
                                       c.cells[r]));
    }
    bytes += t.csv.size();
  }
  for (const auto& [k, v] : attributes) bytes += v.size();
  AtomicFile out(file);
  out.close();
  {
    Lock lock(h5_mutex());
    quiet_hdf5();
    Id fcpl(H5Pcreate(H5P_FILE_CREATE), H5Pclose);
    Id f(H5Fcreate(out.temp_path().c_str(), H5F_ACC_TRUNC, fcpl.get(), H5P_DEFAULT), H5Fclose);
    if (!f) throw ResourceError("cannot write '" + file.string() + "'" + hdf5_says());
    // Numbers as 8 bytes and strings as heap objects: a generous bound is 4× the text plus the metadata.
    reserve_file_space(out.temp_path(), 4 * bytes + (std::uint64_t(4) << 20), file.string());
    // no time stamps: the same tables give the same bytes
    Id gcpl(H5Pcreate(H5P_GROUP_CREATE), H5Pclose);
    H5Pset_obj_track_times(gcpl.get(), 0);
    Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
    H5Pset_obj_track_times(dcpl.get(), 0);
    for (const auto& [k, v] : attributes) write_string_attribute(f.get(), k, v, file);
    for (std::size_t t = 0; t < tables.size(); ++t) {
      Id g(H5Gcreate2(f.get(), tables[t].name.c_str(), H5P_DEFAULT, gcpl.get(), H5P_DEFAULT), H5Gclose);
      if (!g) check(-1, "group " + tables[t].name, file);
      std::string header;
      for (const Column& c : parsed[t]) header += (header.empty() ? "" : ",") + c.name;
      write_string_attribute(g.get(), "columns", header, file);
      for (const Column& c : parsed[t])
        write_column(g.get(), dcpl.get(), c, is_text(tables[t], c.name), tables[t].name, file);
    }
    check(H5Fflush(f.get(), H5F_SCOPE_GLOBAL), "the file", file);
    check(f.reset(), "the file", file);
  }
  shrink_file_to_hdf5_end(out.temp_path(), file.string());
  out.commit();
}

}  // namespace ct::io
