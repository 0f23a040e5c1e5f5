// Helpers shared by the test_io_*.cpp files (volume I/O tests).
#pragma once
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/resource.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <functional>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "ct/io/reader.hpp"
#include "testutil.hpp"

namespace ct::test {

// Values spread over T's range, reproducible; floats include negatives, fractions and large magnitudes.
template <class T>
Volume<T> random_volume(Shape s, Spacing sp, std::uint64_t seed) {
  Volume<T> v(s, sp);
  std::mt19937_64 rng(seed);
  for (auto& x : v) {
    if constexpr (std::is_floating_point_v<T>)
      x = static_cast<T>(std::ldexp(std::uniform_real_distribution<double>(-1, 1)(rng),
                                    std::uniform_int_distribution<int>(-20, 20)(rng)));
    else
      x = static_cast<T>(rng());
  }
  return v;
}

// Bitwise equality of shape and content (NaN-safe).
template <class T>
::testing::AssertionResult same_volume(const Volume<T>& a, const Volume<T>& b) {
  if (a.shape() != b.shape())
    return ::testing::AssertionFailure() << "shape " << to_string(a.shape()) << " vs " << to_string(b.shape());
  if (a.size() && std::memcmp(a.data(), b.data(), a.bytes()) != 0) {
    for (index_t n = 0; n < a.size(); ++n)
      if (std::memcmp(&a[n], &b[n], sizeof(T)) != 0)
        return ::testing::AssertionFailure() << "first difference at linear index " << n << ": " << +a[n] << " vs "
                                             << +b[n];
  }
  return ::testing::AssertionSuccess();
}

inline void write_bytes(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  if (!f) throw std::runtime_error("cannot write " + p.string());
}
inline std::string read_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}
inline void truncate_to(const fs::path& p, std::uintmax_t n) { fs::resize_file(p, n); }
inline void append_bytes(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::app);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}
inline std::string garbage(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::string s(n, '\0');
  for (auto& c : s) c = static_cast<char>(rng());
  return s;
}

// Names in a folder (to check that a writer left nothing behind, temporary files included).
inline std::set<std::string> names_in(const fs::path& dir) {
  std::set<std::string> s;
  for (const auto& e : fs::directory_iterator(dir)) s.insert(e.path().filename().string());
  return s;
}

// Runs f, expects an exception of type E whose message contains every one of `parts`.
template <class E>
::testing::AssertionResult throws_with(const std::function<void()>& f, const std::vector<std::string>& parts) {
  try {
    f();
  } catch (const E& e) {
    const std::string m = e.what();
    for (const auto& p : parts)
      if (m.find(p) == std::string::npos)
        return ::testing::AssertionFailure() << "message lacks '" << p << "': " << m;
    return ::testing::AssertionSuccess() << m;
  } catch (const std::exception& e) {
    return ::testing::AssertionFailure() << "wrong exception type: " << e.what();
  }
  return ::testing::AssertionFailure() << "no exception";
}

// While alive, files this process writes cannot grow beyond `bytes` (write() fails with EFBIG): a disk that
// fills up in the middle of a write.
struct FileSizeLimit {
  rlimit old{};
  explicit FileSizeLimit(rlim_t bytes) {
    signal(SIGXFSZ, SIG_IGN);
    getrlimit(RLIMIT_FSIZE, &old);
    rlimit r = old;
    r.rlim_cur = bytes;
    setrlimit(RLIMIT_FSIZE, &r);
  }
  ~FileSizeLimit() { setrlimit(RLIMIT_FSIZE, &old); }
};

}  // namespace ct::test
