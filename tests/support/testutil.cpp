#include "testutil.hpp"

#include <array>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <sys/wait.h>
#include <unistd.h>

namespace ct::test {

TempDir::TempDir() {
  std::string tmpl = (fs::temp_directory_path() / "ct-test-XXXXXX").string();
  if (!mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp failed");
  path = tmpl;
}
TempDir::~TempDir() {
  std::error_code ec;
  fs::remove_all(path, ec);
}

namespace {
template <class T> const char* npy_descr();
template <> const char* npy_descr<std::uint8_t>() { return "|u1"; }
template <> const char* npy_descr<std::uint16_t>() { return "<u2"; }
template <> const char* npy_descr<std::uint32_t>() { return "<u4"; }
template <> const char* npy_descr<std::int32_t>() { return "<i4"; }
template <> const char* npy_descr<std::int64_t>() { return "<i8"; }
template <> const char* npy_descr<float>() { return "<f4"; }
template <> const char* npy_descr<double>() { return "<f8"; }
}  // namespace

template <class T>
void write_npy(const fs::path& file, const Volume<T>& v) {
  std::ostringstream h;
  h << "{'descr': '" << npy_descr<T>() << "', 'fortran_order': False, 'shape': (" << v.nz() << ", " << v.ny() << ", "
    << v.nx() << "), }";
  std::string header = h.str();
  std::size_t total = 10 + header.size() + 1;
  header.append((64 - total % 64) % 64, ' ');
  header.push_back('\n');
  std::ofstream f(file, std::ios::binary);
  f.write("\x93NUMPY\x01\x00", 8);
  std::uint16_t hl = static_cast<std::uint16_t>(header.size());
  f.write(reinterpret_cast<const char*>(&hl), 2);
  f.write(header.data(), static_cast<std::streamsize>(header.size()));
  f.write(reinterpret_cast<const char*>(v.data()), static_cast<std::streamsize>(v.bytes()));
  if (!f) throw std::runtime_error("cannot write " + file.string());
}

template <class T>
Volume<T> read_npy(const fs::path& file) {
  std::ifstream f(file, std::ios::binary);
  char magic[8];
  f.read(magic, 8);
  if (!f || std::string(magic, 6) != "\x93NUMPY") throw std::runtime_error(file.string() + ": not a .npy file");
  std::uint32_t hl = 0;
  if (magic[6] == 1) {
    std::uint16_t h16;
    f.read(reinterpret_cast<char*>(&h16), 2);
    hl = h16;
  } else {
    f.read(reinterpret_cast<char*>(&hl), 4);
  }
  std::string header(hl, ' ');
  f.read(header.data(), hl);
  if (header.find(npy_descr<T>()) == std::string::npos)
    throw std::runtime_error(file.string() + ": dtype is not " + npy_descr<T>() + ": " + header);
  if (header.find("'fortran_order': False") == std::string::npos)
    throw std::runtime_error(file.string() + ": Fortran order");
  auto a = header.find('(', header.find("'shape'"));
  auto b = header.find(')', a);
  std::vector<index_t> dims;
  std::stringstream ss(header.substr(a + 1, b - a - 1));
  std::string tok;
  while (std::getline(ss, tok, ','))
    if (tok.find_first_not_of(' ') != std::string::npos) dims.push_back(std::stoll(tok));
  while (dims.size() < 3) dims.insert(dims.begin(), 1);
  Volume<T> v(Shape{dims[0], dims[1], dims[2]});
  f.read(reinterpret_cast<char*>(v.data()), static_cast<std::streamsize>(v.bytes()));
  if (!f) throw std::runtime_error(file.string() + ": truncated");
  return v;
}

#define CT_NPY(T)                                                  \
  template void write_npy<T>(const fs::path&, const Volume<T>&); \
  template Volume<T> read_npy<T>(const fs::path&);
CT_NPY(std::uint8_t)
CT_NPY(std::uint16_t)
CT_NPY(std::uint32_t)
CT_NPY(std::int32_t)
CT_NPY(std::int64_t)
CT_NPY(float)
CT_NPY(double)
#undef CT_NPY

int run_python(const std::string& code, const std::vector<std::string>& args, std::string* output) {
  TempDir tmp;
  fs::path script = tmp / "peer.py";
  std::ofstream(script) << code;
  std::string cmd = std::string("'") + CT_PEER_PYTHON + "' '" + script.string() + "'";
  for (const auto& a : args) cmd += " '" + a + "'";
  cmd += " 2>&1";
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return -1;
  std::string out;
  std::array<char, 4096> buf{};
  std::size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) out.append(buf.data(), n);
  int status = pclose(p);
  if (output) *output = out;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

bool peers_available() {
  static const bool ok = run_python("import numpy, scipy.ndimage, skimage.filters\n") == 0;
  return ok;
}

Mask random_mask(Shape s, double p, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::bernoulli_distribution b(p);
  Mask m(s);
  for (auto& v : m) v = b(rng) ? 1 : 0;
  return m;
}

Mask blob_mask(Shape s, int n_blobs, double r_min, double r_max, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uz(0, double(s.nz)), uy(0, double(s.ny)), ux(0, double(s.nx)),
      ur(r_min, r_max);
  Mask m(s);
  for (int b = 0; b < n_blobs; ++b) {
    double cz = uz(rng), cy = uy(rng), cx = ux(rng), r = ur(rng);
    for (index_t i = 0; i < s.nz; ++i)
      for (index_t j = 0; j < s.ny; ++j)
        for (index_t k = 0; k < s.nx; ++k) {
          double dz = double(i) - cz, dy = double(j) - cy, dx = double(k) - cx;
          if (dz * dz + dy * dy + dx * dx <= r * r) m(i, j, k) = 1;
        }
  }
  return m;
}

int run_command(const std::string& command, std::string* output) {
  FILE* p = popen((command + " 2>&1").c_str(), "r");
  if (!p) return -1;
  std::string s;
  char buf[4096];
  std::size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) s.append(buf, n);
  const int st = pclose(p);
  if (output) *output = s;
  return WIFEXITED(st) ? WEXITSTATUS(st) : -1;
}

int ct_cli(const std::string& args, std::string* output) {
  return run_command(std::string(CT_BINARY_DIR) + "/apps/ct " + args, output);
}

std::string slurp(const fs::path& file) {
  std::ifstream in(file);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

Eigen::Matrix3d random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> n;
  return Eigen::Quaterniond(n(rng), n(rng), n(rng), n(rng)).normalized().toRotationMatrix();
}

}  // namespace ct::test
