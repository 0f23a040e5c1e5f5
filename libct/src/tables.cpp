#include "ct/tables.hpp"

#include <fmt/core.h>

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

}  // namespace ct
