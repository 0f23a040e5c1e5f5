// libFuzzer target: the HDF5 reader (libhdf5 underneath). The input is a whole HDF5 file; it is opened (dataset
// "/volume"), checked, and when small enough read, all at once and then by one-slice hyperslab.
#include "ct/io/hdf5.hpp"
#include "fuzz_common.hpp"

// libhdf5 1.10.8 itself leaks small buffers when H5Fopen fails on some corrupt files (first found input:
// tests/data/io/hdf5_open_leak.h5, "actual len exceeds EOA"; no libct frame in the stack, no HDF5 object left
// open). Leaks whose allocation stack is inside libhdf5 are therefore ignored; leaks of libct's own allocations
// are still findings.
extern "C" const char* __lsan_default_suppressions() { return "leak:libhdf5_serial.so\n"; }
// A corrupt length can make libhdf5 ask malloc for exabytes; it handles a NULL answer (and so does a normal
// build), so the sanitizer allocator is told to answer NULL instead of aborting.
extern "C" const char* __asan_default_options() { return "allocator_may_return_null=1"; }

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace ct;
  const auto file = fuzz::scratch() / "f.h5";
  fuzz::write_file(file, data, size);
  try {
    auto r = io::open_hdf5(file);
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
