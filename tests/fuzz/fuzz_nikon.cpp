// libFuzzer target: the Nikon header parsers. The input is header text, parsed as .xtekVolume and as .vgi, and
// then opened through open_nikon both ways against a fixed 240-byte .vol (folders xtek/ and vgi/).
#include "ct/io/nikon.hpp"
#include "fuzz_common.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace ct;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  try {
    io::parse_xtek_volume(text, "fuzz.xtekVolume");
  } catch (const InputError&) {
  }
  try {
    io::parse_vgi(text, "fuzz.vgi");
  } catch (const InputError&) {
  }
  static const auto dirs = [] {
    std::string bytes(240, '\0');
    for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<char>(i * 13);
    for (const char* d : {"xtek", "vgi"}) {
      std::filesystem::create_directories(fuzz::scratch() / d);
      fuzz::write_file(fuzz::scratch() / d / "n.vol", reinterpret_cast<const std::uint8_t*>(bytes.data()), bytes.size());
    }
    return 0;
  }();
  (void)dirs;
  fuzz::write_file(fuzz::scratch() / "xtek" / "n.xtekVolume", data, size);
  fuzz::write_file(fuzz::scratch() / "vgi" / "n.vgi", data, size);
  for (const char* d : {"xtek", "vgi"}) {
    try {
      auto r = io::open_nikon(fuzz::scratch() / d / "n.vol");
      if (r->info().bytes() <= fuzz::kMaxReadBytes) r->read_all();
    } catch (const InputError&) {
    }
  }
  try {  // opened as the .vgi, its Name chooses the data file
    auto r = io::open_nikon(fuzz::scratch() / "vgi" / "n.vgi");
    if (r->info().bytes() <= fuzz::kMaxReadBytes) r->read_all();
  } catch (const InputError&) {
  }
  return 0;
}
