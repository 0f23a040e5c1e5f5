// Test support shared by all tests: temporary folders, random volumes, and the bridge to the peer references
// (Debian's python3-numpy / scipy / scikit-image, run as a child process on .npy files the test writes).
#pragma once
#include <Eigen/Dense>
#include <cstdint>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include "ct/volume.hpp"

namespace ct::test {

namespace fs = std::filesystem;

// A fresh folder under the system temp dir, removed when the object dies.
struct TempDir {
  fs::path path;
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  fs::path operator/(const std::string& name) const { return path / name; }
};

// .npy (format 1.0, little-endian, C order) for uint8/uint16/uint32/int32/int64/float32/float64 arrays.
template <class T>
void write_npy(const fs::path& file, const Volume<T>& v);
template <class T>
Volume<T> read_npy(const fs::path& file);  // shape must be 3D (or 1D/2D, padded with leading 1s)

// Runs the peer python (CT_PEER_PYTHON) on `code` (a script text) with the given arguments.
// Returns the exit code; stdout+stderr go to `output` when given.
int run_python(const std::string& code, const std::vector<std::string>& args = {}, std::string* output = nullptr);
// Runs the `ct` program built beside the tests (CT_BINARY_DIR/apps/ct) with `args` (a shell-quoted string).
// Returns the exit code (-1 when it did not exit normally); stdout+stderr go to `output` when given.
int ct_cli(const std::string& args, std::string* output = nullptr);
// Runs a shell command line the same way (stdout+stderr to `output`; the exit code, -1 when it did not exit).
int run_command(const std::string& command, std::string* output = nullptr);
// The whole file as a string (empty when it cannot be read).
std::string slurp(const fs::path& file);
// A uniformly distributed rotation: a normalised quaternion of four standard normal draws from rng.
Eigen::Matrix3d random_rotation(std::mt19937_64& rng);
// True when the peer python has numpy, scipy and skimage. Tests that need a peer FAIL (not skip) when it is
// missing: setup.sh installs them, so a missing peer is a broken set-up.
bool peers_available();

// A random 0/1 mask with foreground probability p.
Mask random_mask(Shape s, double p, std::uint64_t seed);
// A random mask of blobs (union of random balls) — more like CT data than white noise.
Mask blob_mask(Shape s, int n_blobs, double r_min, double r_max, std::uint64_t seed);

}  // namespace ct::test
