#include "ct/io/atomic_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <random>

#include "ct/error.hpp"

namespace ct::io {

namespace fs = std::filesystem;

namespace {
std::string errno_text(int e) { return std::strerror(e); }

std::string random_suffix() {
  static thread_local std::mt19937_64 rng{std::random_device{}() ^
                                          (static_cast<std::uint64_t>(::getpid()) << 32)};
  static const char* digits = "0123456789abcdefghijklmnopqrstuvwxyz";
  std::string s(10, '0');
  for (auto& c : s) c = digits[rng() % 36];
  return s;
}
}  // namespace

AtomicFile::AtomicFile(fs::path final_path) : final_(std::move(final_path)) {
  if (final_.empty()) throw ResourceError("cannot write a file with an empty name");
  fs::path dir = final_.parent_path();
  if (dir.empty()) dir = ".";
  std::error_code ec;
  if (fs::is_directory(final_, ec))
    throw ResourceError("cannot write '" + final_.string() + "': it is a folder");
  if (!fs::is_directory(dir, ec))
    throw ResourceError("cannot write '" + final_.string() + "': folder '" + dir.string() + "' does not exist");
  for (int attempt = 0; attempt < 100; ++attempt) {
    std::string name = ".";
    name += final_.filename().string();
    name += ".tmp-";
    name += random_suffix();
    fs::path t = dir / name;
    int fd = ::open(t.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0666);
    if (fd >= 0) {
      temp_ = std::move(t);
      fd_ = fd;
      live_ = true;
      return;
    }
    if (errno != EEXIST)
      throw ResourceError("cannot write '" + final_.string() + "': cannot create a file in folder '" + dir.string() +
                          "': " + errno_text(errno));
  }
  throw ResourceError("cannot write '" + final_.string() + "': no free temporary name in '" + dir.string() + "'");
}

AtomicFile::AtomicFile(AtomicFile&& o) noexcept
    : final_(std::move(o.final_)), temp_(std::move(o.temp_)), fd_(o.fd_), committed_(o.committed_), live_(o.live_) {
  o.fd_ = -1;
  o.live_ = false;
}

AtomicFile::~AtomicFile() { abort(); }

void AtomicFile::write_all(const void* data, std::size_t n) {
  if (fd_ < 0) throw ResourceError("cannot write '" + final_.string() + "': file already closed");
  const char* p = static_cast<const char*>(data);
  while (n > 0) {
    ssize_t w = ::write(fd_, p, n > (std::size_t(1) << 30) ? (std::size_t(1) << 30) : n);
    if (w < 0) {
      if (errno == EINTR) continue;
      throw ResourceError("cannot write '" + final_.string() + "': " + errno_text(errno));
    }
    if (w == 0) throw ResourceError("cannot write '" + final_.string() + "': write returned 0");
    p += w;
    n -= static_cast<std::size_t>(w);
  }
}

void AtomicFile::close() {
  if (fd_ >= 0) {
    int r = ::close(fd_);
    fd_ = -1;
    if (r != 0 && errno != EINTR) throw ResourceError("cannot write '" + final_.string() + "': " + errno_text(errno));
  }
}

void AtomicFile::commit(bool sync) {
  if (committed_) return;
  if (!live_) throw ResourceError("cannot commit '" + final_.string() + "': temporary file is gone");
  try {
    if (sync) {
      if (fd_ < 0) fd_ = ::open(temp_.c_str(), O_RDONLY | O_CLOEXEC);
      if (fd_ < 0 || ::fsync(fd_) != 0)
        throw ResourceError("cannot write '" + final_.string() + "': fsync failed: " + errno_text(errno));
    }
    close();
    if (::rename(temp_.c_str(), final_.c_str()) != 0)
      throw ResourceError("cannot write '" + final_.string() + "': rename failed: " + errno_text(errno));
  } catch (...) {
    abort();
    throw;
  }
  live_ = false;
  committed_ = true;
}

void AtomicFile::abort() noexcept {
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
  }
  if (live_) {
    ::unlink(temp_.c_str());
    live_ = false;
  }
}

}  // namespace ct::io
