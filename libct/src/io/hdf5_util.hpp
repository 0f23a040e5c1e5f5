// Private to libct's HDF5 code (hdf5.cpp, hdf5_tables.cpp): the process-wide lock, error-stack reading, an owned
// hid_t, and the disk-space reservation that keeps libhdf5 from ever failing a write.
#pragma once
#include <hdf5.h>

#include <cstdint>
#include <filesystem>
#include <mutex>
#include <string>

namespace ct::io::hdf5_detail {

// One lock for every HDF5 call: Debian's libhdf5 is built without thread safety.
inline std::mutex& h5_mutex() {
  static std::mutex m;
  return m;
}
using Lock = std::lock_guard<std::mutex>;

inline void quiet_hdf5() {
  static bool done = false;
  if (!done) {
    H5open();
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // errors are read from the stack, never printed
    done = true;
  }
}

inline herr_t walk_cb(unsigned n, const H5E_error2_t* e, void* data) {
  auto* s = static_cast<std::string*>(data);
  if (e && e->desc && *e->desc) {
    if (n == 0) s->clear();
    *s = e->desc;  // walking downward, the last one is the innermost cause
  }
  return 0;
}
// The innermost message of the HDF5 error stack (then cleared), as " (HDF5: ...)".
inline std::string hdf5_says() {
  std::string s;
  H5Ewalk2(H5E_DEFAULT, H5E_WALK_DOWNWARD, walk_cb, &s);
  H5Eclear2(H5E_DEFAULT);
  return s.empty() ? std::string() : " (HDF5: " + s + ")";
}

// An owned hid_t with its close function.
class Id {
 public:
  Id() = default;
  Id(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  Id(Id&& o) noexcept : id_(o.id_), close_(o.close_) { o.id_ = -1; }
  Id& operator=(Id&& o) noexcept {
    if (this != &o) {
      reset();
      id_ = o.id_;
      close_ = o.close_;
      o.id_ = -1;
    }
    return *this;
  }
  ~Id() { reset(); }
  hid_t get() const { return id_; }
  explicit operator bool() const { return id_ >= 0; }
  herr_t reset() {
    herr_t r = 0;
    if (id_ >= 0 && close_) r = close_(id_);
    id_ = -1;
    return r;
  }

 private:
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};


// libhdf5 (1.10) cannot recover from a failed write: the file it then fails to close is left half-destroyed in its
// tables and crashes the process when the library shuts down at exit. So a writer reserves `bound` bytes for the
// temporary file before HDF5 writes at all: a disk that is too small (or a file-size limit) is a ResourceError
// naming `source` here. Returns false when the filesystem has no fallocate() (then written without it).
bool reserve_file_space(const std::filesystem::path& temp, std::uint64_t bound, const std::string& source);
// After closing: cut the reservation back to HDF5's end of allocation.
void shrink_file_to_hdf5_end(const std::filesystem::path& temp, const std::string& source);

}  // namespace ct::io::hdf5_detail
