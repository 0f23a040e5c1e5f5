// Shared by the libFuzzer targets: a private scratch folder (in /dev/shm when it exists) where each input is
// written as a file, since the readers take paths; and the one rule every target checks: a reader may only
// answer garbage with ct::InputError (anything else escaping, a crash, a leak or a hang is a finding).
#pragma once
#include <unistd.h>

#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

namespace ct::fuzz {

inline const std::filesystem::path& scratch() {
  static const std::filesystem::path dir = [] {
    std::filesystem::path base = std::filesystem::exists("/dev/shm") ? "/dev/shm" : std::filesystem::temp_directory_path();
    auto d = base / ("ct-fuzz-" + std::to_string(::getpid()));
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

inline void write_file(const std::filesystem::path& p, const std::uint8_t* data, std::size_t size) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
}

// Volumes larger than this are opened but not read (libFuzzer's default memory limit is 2 GB).
constexpr std::uint64_t kMaxReadBytes = std::uint64_t(16) << 20;

}  // namespace ct::fuzz
