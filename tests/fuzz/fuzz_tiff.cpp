// libFuzzer target: the TIFF reader (libtiff underneath). The input is a whole TIFF file; it is opened, every page
// is checked, and when small enough the volume is read, all at once and then its last slice alone.
#include "ct/io/tiff.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace ct;
  const auto file = fuzz::scratch() / "f.tif";
  fuzz::write_file(file, data, size);
  try {
    auto r = io::open_tiff(file);
    if (r->info().bytes() <= fuzz::kMaxReadBytes) {
      r->read_all();
      const index_t nz = r->info().shape.nz;
      std::string slice(static_cast<std::size_t>(r->info().bytes() / static_cast<std::uint64_t>(nz)), '\0');
      r->read(nz - 1, 1, slice.data());
    }
  } catch (const InputError&) {
  }
  return 0;
}
