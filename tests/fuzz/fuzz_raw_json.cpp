// libFuzzer target: the raw + JSON sidecar reader. The input is the sidecar text; it is parsed directly
// (parse_sidecar) and through the whole open path against a fixed 96-byte data file.
#include "ct/io/raw_json.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace ct;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    io::parse_sidecar(text, "fuzz.json");
  } catch (const InputError&) {
  }
  static const auto raw = [] {
    auto p = fuzz::scratch() / "v.raw";
    std::string bytes(96, '\0');
    for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<char>(i * 37);
    fuzz::write_file(p, reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
    return p;
  }();
  fuzz::write_file(fuzz::scratch() / "v.raw.json", data, size);
  try {
    io::OpenOptions o;
    o.reject_nan = true;
    auto r = io::open_raw_json(raw, o);
    if (r->info().bytes() <= fuzz::kMaxReadBytes) r->read_all();
  } catch (const InputError&) {
  }
  return 0;
}
