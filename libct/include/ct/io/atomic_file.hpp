// AtomicFile: write a file under a temporary name in the same folder, then rename it over the final name only
// once everything has been written. Shared by every libct writer, so that no half-written output is ever left
// behind: on failure, exception or destruction without commit() the temporary file is removed.
//
//   AtomicFile f("/out/vol.raw");       // creates "/out/.vol.raw.tmp-<random>" (O_EXCL, mode 0666 & ~umask)
//   write(f.fd(), ...);                 // or f.close() and let a library (libtiff, HDF5) reopen f.temp_path()
//   f.commit();                         // fsync (unless disabled), close, rename(temp, final)
//
// The temporary file lives in the final file's folder so that rename() is atomic (same file system). A folder
// that does not exist or cannot be written raises ResourceError naming it, before anything is written.
#pragma once
#include <filesystem>
#include <string>

namespace ct::io {

class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path final_path);
  ~AtomicFile();  // removes the temporary file unless committed
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  AtomicFile(AtomicFile&& o) noexcept;
  AtomicFile& operator=(AtomicFile&&) = delete;

  const std::filesystem::path& final_path() const { return final_; }
  const std::filesystem::path& temp_path() const { return temp_; }
  // Descriptor of the open temporary file (O_WRONLY), -1 after close().
  int fd() const { return fd_; }
  // Writes all n bytes at the current position; ResourceError (naming the final file) on failure (disk full...).
  void write_all(const void* data, std::size_t n);
  // Closes the descriptor, for libraries that reopen temp_path() by name.
  void close();
  // fsync (when sync), close, rename over final_path(). ResourceError on failure (the temp file is then removed).
  void commit(bool sync = true);
  // Removes the temporary file now (idempotent). Never throws.
  void abort() noexcept;
  bool committed() const { return committed_; }

 private:
  std::filesystem::path final_, temp_;
  int fd_ = -1;
  bool committed_ = false;
  bool live_ = false;  // the temporary file exists and is ours
};

}  // namespace ct::io
