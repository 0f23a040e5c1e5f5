#include "ct/io/hdf5.hpp"

#include <fcntl.h>
#include <fmt/core.h>
#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <mutex>
#include <vector>

#include "ct/io/atomic_file.hpp"
#include "ct/io/raw_json.hpp"
#include "hdf5_util.hpp"

namespace ct::io {

namespace hdf5_detail {

bool reserve_file_space(const fs::path& temp, std::uint64_t bound, const std::string& source) {
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd < 0) return false;
  const int r = ::fallocate(fd, 0, 0, static_cast<off_t>(bound));
  const int e = errno;
  ::close(fd);
  if (r != 0 && e != EOPNOTSUPP && e != ENOSYS)
    throw ResourceError(fmt::format("cannot write '{}': cannot reserve {} bytes for it: {}", source, bound,
                                    std::strerror(e)));
  return r == 0;
}

void shrink_file_to_hdf5_end(const fs::path& temp, const std::string& source) {
  haddr_t eoa = HADDR_UNDEF;
  {
    Lock lock(h5_mutex());
    Id f(H5Fopen(temp.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
    if (!f || H5Fget_eoa(f.get(), &eoa) < 0 || eoa == HADDR_UNDEF)
      throw ResourceError("cannot write '" + source + "': cannot reopen what was written" + hdf5_says());
  }
  std::error_code ec;
  if (fs::file_size(temp, ec) > eoa && ::truncate(temp.c_str(), static_cast<off_t>(eoa)) != 0)
    throw ResourceError(fmt::format("cannot write '{}': truncate failed: {}", source, std::strerror(errno)));
}

}  // namespace hdf5_detail

using namespace hdf5_detail;

namespace {

hid_t native_type(DType t) {
  switch (t) {
    case DType::u8: return H5T_NATIVE_UINT8;
    case DType::u16: return H5T_NATIVE_UINT16;
    case DType::u32: return H5T_NATIVE_UINT32;
    case DType::f32: return H5T_NATIVE_FLOAT;
  }
  return H5T_NATIVE_UINT8;
}

herr_t list_cb(hid_t, const char* name, const H5L_info_t*, void* data) {
  auto* v = static_cast<std::vector<std::string>*>(data);
  v->push_back(name);
  return v->size() >= 20 ? 1 : 0;
}
std::string top_level_names(hid_t file) {
  std::vector<std::string> names;
  hsize_t idx = 0;
  H5Literate(file, H5_INDEX_NAME, H5_ITER_INC, &idx, list_cb, &names);
  H5Eclear2(H5E_DEFAULT);
  if (names.empty()) return "the file holds no objects";
  std::string s = "top-level names: ";
  for (std::size_t i = 0; i < names.size(); ++i) s += (i ? ", " : "") + names[i];
  return s;
}

// True when every component of `path` exists (H5Lexists needs the parents to exist).
bool link_exists(hid_t file, const std::string& path) {
  if (path.empty() || path == "/") return false;
  std::size_t pos = path[0] == '/' ? 1 : 0;
  while (true) {
    std::size_t next = path.find('/', pos);
    std::string part = path.substr(0, next);
    if (!part.empty() && part != "/") {
      htri_t e = H5Lexists(file, part.c_str(), H5P_DEFAULT);
      if (e <= 0) {
        H5Eclear2(H5E_DEFAULT);
        return false;
      }
    }
    if (next == std::string::npos) return true;
    pos = next + 1;
  }
}

std::string type_text(hid_t t) {
  const H5T_class_t c = H5Tget_class(t);
  const std::size_t size = H5Tget_size(t);
  if (c == H5T_INTEGER) return fmt::format("{}int{}", H5Tget_sign(t) == H5T_SGN_NONE ? "u" : "", 8 * size);
  if (c == H5T_FLOAT) return fmt::format("float{}", 8 * size);
  static const char* names[] = {"time", "string", "bitfield", "opaque", "compound", "reference", "enum", "vlen", "array"};
  if (c >= H5T_TIME && c <= H5T_ARRAY) return names[c - H5T_TIME];
  return "unknown type";
}

class Hdf5Reader final : public SlabReader {
 public:
  Hdf5Reader(VolumeInfo info, Id file, Id dset, std::string dataset)
      : SlabReader(std::move(info)), file_(std::move(file)), dset_(std::move(dset)), name_(std::move(dataset)) {}
  ~Hdf5Reader() override {
    Lock lock(h5_mutex());
    dset_.reset();
    file_.reset();
  }

 protected:
  void read_impl(index_t z0, index_t n, void* dst) override {
    Lock lock(h5_mutex());
    Id fspace(H5Dget_space(dset_.get()), H5Sclose);
    const hsize_t start[3] = {static_cast<hsize_t>(z0), 0, 0};
    const hsize_t count[3] = {static_cast<hsize_t>(n), static_cast<hsize_t>(info_.shape.ny),
                              static_cast<hsize_t>(info_.shape.nx)};
    Id mspace(H5Screate_simple(3, count, nullptr), H5Sclose);
    if (!fspace || !mspace || H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, start, nullptr, count, nullptr) < 0 ||
        H5Dread(dset_.get(), native_type(info_.dtype), mspace.get(), fspace.get(), H5P_DEFAULT, dst) < 0)
      throw InputError(fmt::format("'{}': cannot read slices [{}, {}) of dataset {}{}", info_.source, z0, z0 + n, name_,
                                   hdf5_says()));
  }

 private:
  Id file_, dset_;
  std::string name_;
};

std::optional<Spacing> read_spacing_attribute(hid_t dset, const std::string& where) {
  const char* attr = "voxel_size_mm";
  htri_t has = H5Aexists(dset, attr);
  if (has < 0) throw InputError(where + ": cannot look for attribute voxel_size_mm" + hdf5_says());
  if (has == 0) return std::nullopt;
  Id a(H5Aopen(dset, attr, H5P_DEFAULT), H5Aclose);
  if (!a) throw InputError(where + ": cannot open attribute voxel_size_mm" + hdf5_says());
  Id space(H5Aget_space(a.get()), H5Sclose);
  Id type(H5Aget_type(a.get()), H5Tclose);
  const hssize_t npts = space ? H5Sget_simple_extent_npoints(space.get()) : -1;
  const H5T_class_t c = type ? H5Tget_class(type.get()) : H5T_NO_CLASS;
  if ((c != H5T_FLOAT && c != H5T_INTEGER) || (npts != 1 && npts != 3))
    throw InputError(fmt::format("{}: attribute voxel_size_mm must be 1 or 3 numbers (z, y, x), found {} value(s) of {}",
                                 where, npts, type ? type_text(type.get()) : std::string("unknown type")));
  double v[3] = {0, 0, 0};
  if (H5Aread(a.get(), H5T_NATIVE_DOUBLE, v) < 0)
    throw InputError(where + ": cannot read attribute voxel_size_mm" + hdf5_says());
  if (npts == 1) v[1] = v[2] = v[0];
  for (double d : v)
    if (!(d > 0) || !std::isfinite(d))
      throw InputError(fmt::format("{}: attribute voxel_size_mm = ({}, {}, {}) must be positive", where, v[0], v[1], v[2]));
  return Spacing{v[0], v[1], v[2]};
}

}  // namespace

std::unique_ptr<SlabReader> open_hdf5(const fs::path& file, const OpenOptions& opts) {
  const std::string src = file.string();
  std::error_code ec;
  if (!fs::exists(file, ec)) throw InputError("'" + src + "' does not exist");
  if (!fs::is_regular_file(file, ec)) throw InputError("'" + src + "' is not a regular file");
  const std::uint64_t size = fs::file_size(file, ec);
  if (ec) throw InputError("cannot read '" + src + "': " + ec.message());
  if (size == 0) throw InputError("'" + src + "' is empty (expected an HDF5 file)");
  const std::string& name = opts.dataset;
  const std::string where = "'" + src + "' dataset " + name;

  Lock lock(h5_mutex());
  quiet_hdf5();
  const htri_t is = H5Fis_hdf5(file.c_str());
  if (is <= 0) {
    H5Eclear2(H5E_DEFAULT);
    throw InputError("'" + src + "' is not an HDF5 file (no HDF5 signature)");
  }
  Id fapl(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  H5Pset_fclose_degree(fapl.get(), H5F_CLOSE_STRONG);
  Id f(H5Fopen(file.c_str(), H5F_ACC_RDONLY, fapl.get()), H5Fclose);
  if (!f) {
    const std::string why = hdf5_says();
    if (why.find("truncated file") != std::string::npos)
      throw InputError("'" + src + "' is truncated: it ends before its HDF5 end of file" + why);
    throw InputError("'" + src + "' cannot be opened as HDF5 (corrupt?)" + why);
  }
  haddr_t eoa = 0;
  hsize_t userblock = 0;
  {
    Id fcpl(H5Fget_create_plist(f.get()), H5Pclose);
    if (fcpl) H5Pget_userblock(fcpl.get(), &userblock);
  }
  if (H5Fget_eoa(f.get(), &eoa) >= 0 && eoa != HADDR_UNDEF && size > static_cast<std::uint64_t>(eoa) + userblock)
    throw InputError(fmt::format("'{}' is oversized: HDF5 ends at byte {}, but the file has {} bytes ({} bytes of "
                                 "trailing garbage)",
                                 src, eoa + userblock, size, size - eoa - userblock));
  H5Eclear2(H5E_DEFAULT);
  if (!link_exists(f.get(), name))
    throw InputError(fmt::format("'{}' has no dataset '{}' ({})", src, name, top_level_names(f.get())));
  Id d(H5Dopen2(f.get(), name.c_str(), H5P_DEFAULT), H5Dclose);
  if (!d) throw InputError(where + " is not a readable dataset" + hdf5_says());

  Id space(H5Dget_space(d.get()), H5Sclose);
  const int rank = space ? H5Sget_simple_extent_ndims(space.get()) : -1;
  if (rank != 3) throw InputError(fmt::format("{} has rank {}, expected 3 (nz, ny, nx)", where, rank));
  hsize_t dims[3] = {0, 0, 0}, maxdims[3] = {0, 0, 0};
  H5Sget_simple_extent_dims(space.get(), dims, maxdims);
  for (hsize_t x : dims)
    if (x == 0 || x > (hsize_t(1) << 40))
      throw InputError(fmt::format("{} has shape ({}, {}, {}): extents must be positive", where, dims[0], dims[1], dims[2]));

  Id type(H5Dget_type(d.get()), H5Tclose);
  if (!type) throw InputError(where + ": cannot read its type" + hdf5_says());
  const H5T_class_t cls = H5Tget_class(type.get());
  const std::size_t tsize = H5Tget_size(type.get());
  DType dt;
  if (cls == H5T_INTEGER && H5Tget_sign(type.get()) == H5T_SGN_NONE && (tsize == 1 || tsize == 2 || tsize == 4))
    dt = tsize == 1 ? DType::u8 : tsize == 2 ? DType::u16 : DType::u32;
  else if (cls == H5T_FLOAT && tsize == 4)
    dt = DType::f32;
  else
    throw InputError(fmt::format("{} holds {} (expected uint8, uint16, uint32 or float32)", where, type_text(type.get())));

  // Filters must be available, else reading fails halfway; and a chunk cache that holds one layer of chunks.
  std::string detail = "dataset " + name;
  // The storage layout is checked against the shape first: libhdf5 1.10 reads past its own buffers when a corrupt
  // file's chunks are larger than a fixed extent or its compact/contiguous storage is not the dataset's size
  // (found by fuzz_hdf5; tests/data/io/hdf5_chunk_beyond_extent*.h5).
  Id dcpl(H5Dget_create_plist(d.get()), H5Pclose);
  if (!dcpl) throw InputError(where + ": cannot read its creation properties" + hdf5_says());
  const H5D_layout_t layout = H5Pget_layout(dcpl.get());
  const std::uint64_t expect_bytes = checked_volume_bytes(
      {static_cast<index_t>(dims[0]), static_cast<index_t>(dims[1]), static_cast<index_t>(dims[2])}, dt, src);
  const std::uint64_t stored = H5Dget_storage_size(d.get());
  if (layout == H5D_COMPACT && stored != expect_bytes)
    throw InputError(fmt::format("{} is corrupt: compact storage of {} bytes for {} bytes of data", where, stored,
                                 expect_bytes));
  if (layout == H5D_CONTIGUOUS && stored != 0 && stored != expect_bytes)
    throw InputError(fmt::format("{} is corrupt: contiguous storage of {} bytes for {} bytes of data", where, stored,
                                 expect_bytes));
  if (layout != H5D_COMPACT && layout != H5D_CONTIGUOUS && layout != H5D_CHUNKED)
    throw InputError(fmt::format("{} has an unsupported storage layout ({})", where, static_cast<int>(layout)));
  Id dapl;
  if (layout == H5D_CHUNKED) {
    hsize_t chunk[3] = {0, 0, 0};
    if (H5Pget_chunk(dcpl.get(), 3, chunk) != 3)
      throw InputError(where + ": cannot read its chunk shape" + hdf5_says());
    for (int i = 0; i < 3; ++i)
      if (chunk[i] == 0 || (maxdims[i] != H5S_UNLIMITED && chunk[i] > maxdims[i]) || chunk[i] > (hsize_t(1) << 32))
        throw InputError(fmt::format("{} is corrupt: chunks ({}, {}, {}) do not fit its shape ({}, {}, {})", where,
                                     chunk[0], chunk[1], chunk[2], dims[0], dims[1], dims[2]));
    if (double(chunk[0]) * double(chunk[1]) * double(chunk[2]) * double(tsize) >= 4294967296.0)
      throw InputError(fmt::format("{} is corrupt: chunks ({}, {}, {}) exceed HDF5's 4 GiB", where, chunk[0], chunk[1],
                                   chunk[2]));
    {
      const double chunk_bytes = double(chunk[0]) * double(chunk[1]) * double(chunk[2]) * double(tsize);
      const double per_layer = std::ceil(double(dims[1]) / double(chunk[1])) * std::ceil(double(dims[2]) / double(chunk[2]));
      const double cache = std::min(per_layer * chunk_bytes + chunk_bytes, double(std::size_t(256) << 20));
      const std::size_t slots = static_cast<std::size_t>(std::clamp(per_layer * 100.0, 521.0, 1000003.0)) | 1;
      dapl = Id(H5Pcreate(H5P_DATASET_ACCESS), H5Pclose);
      H5Pset_chunk_cache(dapl.get(), slots, static_cast<std::size_t>(cache), 1.0);
      detail += fmt::format(", chunks ({}, {}, {})", chunk[0], chunk[1], chunk[2]);
    }
    const int nf = H5Pget_nfilters(dcpl.get());
    for (int i = 0; i < nf; ++i) {
      unsigned flags = 0, cd[8];
      std::size_t ncd = 8;
      char fname[64] = {0};
      unsigned fconfig = 0;
      const H5Z_filter_t id = H5Pget_filter2(dcpl.get(), static_cast<unsigned>(i), &flags, &ncd, cd, sizeof fname, fname, &fconfig);
      if (id < 0) continue;
      if (H5Zfilter_avail(id) <= 0)
        throw InputError(fmt::format("{} is compressed with filter {} ('{}'), which this HDF5 library cannot decode",
                                     where, static_cast<int>(id), fname));
      detail += fmt::format(", {}", fname[0] ? fname : "filter");
    }
  }
  H5Eclear2(H5E_DEFAULT);
  if (dapl) {
    Id d2(H5Dopen2(f.get(), name.c_str(), dapl.get()), H5Dclose);
    if (d2) d = std::move(d2);
  }
  std::optional<Spacing> sp = read_spacing_attribute(d.get(), where);

  VolumeInfo info;
  info.shape = {static_cast<index_t>(dims[0]), static_cast<index_t>(dims[1]), static_cast<index_t>(dims[2])};
  info.dtype = dt;
  info.source = src;
  info.format = Format::hdf5;
  info.detail = detail;
  checked_volume_bytes(info.shape, info.dtype, src);
  if (auto side = find_sidecar(file)) {
    Sidecar s = read_sidecar(*side);
    if (s.shape && *s.shape != info.shape)
      throw InputError(fmt::format("'{}' says shape {}, but {} has {}", side->string(), to_string(*s.shape), where,
                                   to_string(info.shape)));
    if (s.dtype && *s.dtype != info.dtype)
      throw InputError(fmt::format("'{}' says dtype {}, but {} holds {}", side->string(), dtype_name(*s.dtype), where,
                                   dtype_name(info.dtype)));
    if (s.spacing) sp = s.spacing;
  }
  if (opts.shape && *opts.shape != info.shape)
    throw InputError(fmt::format("{} has shape {}, but {} was expected", where, to_string(info.shape), to_string(*opts.shape)));
  if (opts.dtype && *opts.dtype != info.dtype)
    throw InputError(fmt::format("{} holds {}, but {} was expected", where, dtype_name(info.dtype), dtype_name(*opts.dtype)));
  if (opts.spacing) sp = opts.spacing;
  if (sp) {
    info.spacing = *sp;
    info.spacing_known = true;
  }
  auto r = std::make_unique<Hdf5Reader>(std::move(info), std::move(f), std::move(d), name);
  r->set_reject_nan(opts.reject_nan);
  return r;
}

// ---------------------------------------------------------------------------------------------- writing

namespace {

class Hdf5Writer final : public SlabWriter {
 public:
  Hdf5Writer(const fs::path& path, VolumeInfo info, const WriteOptions& opts)
      : SlabWriter(std::move(info)), file_(path), sync_(opts.fsync) {
    if (opts.deflate_level < 0 || opts.deflate_level > 9)
      throw ParameterError(fmt::format("HDF5 deflate level {} for '{}' must be in 0..9", opts.deflate_level, path.string()));
    if (opts.dataset.empty() || opts.dataset == "/")
      throw ParameterError("HDF5 dataset name for '" + path.string() + "' must not be empty");
    const Shape& s = info_.shape;
    chunk_[0] = static_cast<hsize_t>(std::min<index_t>(s.nz, 16));
    chunk_[1] = static_cast<hsize_t>(std::min<index_t>(s.ny, 256));
    chunk_[2] = static_cast<hsize_t>(std::min<index_t>(s.nx, 256));
    file_.close();
    Lock lock(h5_mutex());
    try {
      create(path, opts);
    } catch (...) {
      d_.reset();  // close under the lock; then file_ removes the temporary file
      f_.reset();
      throw;
    }
  }

  void create(const fs::path& path, const WriteOptions& opts) {
    const Shape& s = info_.shape;
    quiet_hdf5();
    f_ = Id(H5Fcreate(file_.temp_path().c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
    if (!f_) throw ResourceError("cannot write '" + path.string() + "'" + hdf5_says());
    reserve_space();
    const hsize_t dims[3] = {static_cast<hsize_t>(s.nz), static_cast<hsize_t>(s.ny), static_cast<hsize_t>(s.nx)};
    Id space(H5Screate_simple(3, dims, nullptr), H5Sclose);
    Id dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
    Id lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
    H5Pset_create_intermediate_group(lcpl.get(), 1);
    H5Pset_chunk(dcpl.get(), 3, chunk_);
    if (opts.deflate_level > 0) {
      if (H5Zfilter_avail(H5Z_FILTER_DEFLATE) <= 0)
        throw ResourceError("cannot write '" + path.string() + "': this HDF5 library has no deflate filter");
      if (dtype_size(info_.dtype) > 1) H5Pset_shuffle(dcpl.get());
      H5Pset_deflate(dcpl.get(), static_cast<unsigned>(opts.deflate_level));
    }
    d_ = Id(H5Dcreate2(f_.get(), opts.dataset.c_str(), native_type(info_.dtype), space.get(), lcpl.get(), dcpl.get(),
                       H5P_DEFAULT),
            H5Dclose);
    if (!d_) throw ResourceError("cannot write dataset " + opts.dataset + " in '" + path.string() + "'" + hdf5_says());
    const hsize_t three = 3;
    Id aspace(H5Screate_simple(1, &three, nullptr), H5Sclose);
    Id a(H5Acreate2(d_.get(), "voxel_size_mm", H5T_IEEE_F64LE, aspace.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
    const double v[3] = {info_.spacing.z_mm, info_.spacing.y_mm, info_.spacing.x_mm};
    if (!a || H5Awrite(a.get(), H5T_NATIVE_DOUBLE, v) < 0)
      throw ResourceError("cannot write attribute voxel_size_mm in '" + path.string() + "'" + hdf5_says());
    info_.detail = "dataset " + opts.dataset;
  }

  ~Hdf5Writer() override {
    Lock lock(h5_mutex());
    d_.reset();
    f_.reset();
    H5Eclear2(H5E_DEFAULT);
  }  // then file_ removes the temporary file unless committed

 protected:
  void write_impl(const AnyView& v) override {
    const std::size_t es = dtype_size(info_.dtype);
    const std::size_t row = std::size_t(info_.shape.nx) * es, slice = row * std::size_t(info_.shape.ny);
    const index_t cz = static_cast<index_t>(chunk_[0]);
    index_t i = 0;
    // Whole chunk layers straight from a contiguous input.
    if (filled_ == 0 && v.contiguous() && v.shape().nz >= cz) {
      const index_t n = (v.shape().nz / cz) * cz;
      write_rows(v.data(), n);
      i = n;
    }
    if (i == v.shape().nz) return;
    layer_.resize(std::size_t(cz) * slice);
    for (; i < v.shape().nz; ++i) {
      char* dst = layer_.data() + std::size_t(filled_) * slice;
      for (index_t j = 0; j < info_.shape.ny; ++j) std::memcpy(dst + std::size_t(j) * row, v.row(i, j), row);
      if (++filled_ == cz) flush();
    }
  }

  void commit_impl() override {
    if (filled_ > 0) flush();
    {
      Lock lock(h5_mutex());
      const herr_t a = d_.reset();
      const herr_t b = H5Fflush(f_.get(), H5F_SCOPE_GLOBAL);
      const herr_t c = f_.reset();
      if (a < 0 || b < 0 || c < 0) throw ResourceError("cannot write '" + info_.source + "'" + hdf5_says());
    }
    if (reserved_) shrink_to_hdf5_end();
    file_.commit(sync_);
  }

 private:
  // libhdf5 (1.10) cannot recover from a write error (see reserve_file_space): the whole uncompressed size, plus
  // room for deflate's worst case and the metadata, is reserved before any voxel is written.
  void reserve_space() {
    reserved_ = reserve_file_space(file_.temp_path(), info_.bytes() + info_.bytes() / 64 + (std::uint64_t(4) << 20),
                                   info_.source);
  }
  void shrink_to_hdf5_end() { shrink_file_to_hdf5_end(file_.temp_path(), info_.source); }

  void flush() {
    write_rows(layer_.data(), filled_);
    filled_ = 0;
  }
  // n contiguous slices at z = written_.
  void write_rows(const void* data, index_t n) {
    Lock lock(h5_mutex());
    Id fspace(H5Dget_space(d_.get()), H5Sclose);
    const hsize_t start[3] = {static_cast<hsize_t>(written_), 0, 0};
    const hsize_t count[3] = {static_cast<hsize_t>(n), static_cast<hsize_t>(info_.shape.ny),
                              static_cast<hsize_t>(info_.shape.nx)};
    Id mspace(H5Screate_simple(3, count, nullptr), H5Sclose);
    if (!fspace || !mspace || H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, start, nullptr, count, nullptr) < 0 ||
        H5Dwrite(d_.get(), native_type(info_.dtype), mspace.get(), fspace.get(), H5P_DEFAULT, data) < 0)
      throw ResourceError(fmt::format("cannot write slices [{}, {}) of '{}'{}", written_, written_ + n, info_.source,
                                      hdf5_says()));
    written_ += n;
  }

  AtomicFile file_;
  bool sync_;
  Id f_, d_;
  hsize_t chunk_[3] = {1, 1, 1};
  bool reserved_ = false;
  std::vector<char> layer_;
  index_t filled_ = 0, written_ = 0;
};

}  // namespace

std::unique_ptr<SlabWriter> open_hdf5_writer(const fs::path& file, Shape shape, DType dtype, Spacing spacing,
                                             const WriteOptions& opts) {
  VolumeInfo info;
  info.shape = shape;
  info.dtype = dtype;
  info.spacing = spacing;
  info.spacing_known = true;
  info.source = file.string();
  info.format = Format::hdf5;
  return std::make_unique<Hdf5Writer>(file, std::move(info), opts);
}

void write_hdf5(const fs::path& file, AnyView v, const WriteOptions& opts) {
  auto w = open_hdf5_writer(file, v.shape(), v.dtype(), v.spacing(), opts);
  w->write(v);
  w->commit();
}

}  // namespace ct::io
