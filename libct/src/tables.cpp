#include "ct/tables.hpp"

#include <unistd.h>

#include <fmt/core.h>

#include "ct/error.hpp"
#include "ct/io/atomic_file.hpp"

namespace ct {

std::string components_csv(const RunLabels& rl) {
  std::string s = "id,voxels,x,y,z,box_x0,box_y0,box_z0,box_x1,box_y1,box_z1\n";
  for (index_t l = 1; l <= rl.n_components; ++l) {
    const auto& c = rl.component(static_cast<std::uint32_t>(l));
    const auto m = c.centroid_vox();
    s += fmt::format("{},{},{:.4f},{:.4f},{:.4f},{},{},{},{},{},{}\n", l, c.voxels, m.x() + double(rl.origin.x),
                     m.y() + double(rl.origin.y), m.z() + double(rl.origin.z), c.box_lo.x + rl.origin.x,
                     c.box_lo.y + rl.origin.y, c.box_lo.z + rl.origin.z, c.box_hi.x + rl.origin.x,
                     c.box_hi.y + rl.origin.y, c.box_hi.z + rl.origin.z);
  }
  return s;
}

void write_text_file(const std::filesystem::path& path, const std::string& text) {
  io::AtomicFile f(path);
  f.write_all(text.data(), text.size());
  f.commit();
}

void make_output_dir(const std::filesystem::path& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir))
    throw ResourceError(fmt::format("cannot create the output folder '{}': {}", dir.string(),
                                    ec ? ec.message() : "not a folder"));
  if (access(dir.c_str(), W_OK) != 0)
    throw ResourceError(fmt::format("the output folder '{}' is not writable", dir.string()));
}

}  // namespace ct
