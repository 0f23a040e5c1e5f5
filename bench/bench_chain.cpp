// The paper-scale chain: a 1500³ 16-bit scan (3.4×10⁹ voxels, 6.75 GB) made on disk slab by slab, then
// `ct segment` (read → Otsu → binarize → erode → label) timed with its peak RSS by bench/run_chain.sh.
//   bench_chain make N FILE.raw [COUNT]   render a random packing of COUNT (default 240) α = 10 hexapods
//                                         (d = 3 mm, L = 30 mm) at 0.08 mm/voxel into an N³ raw + JSON sidecar,
//                                         blur σ = 1 voxel, noise σ = 10 % of the contrast; writes FILE.scene.json
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include <fmt/core.h>

#include "ct/io/reader.hpp"
#include "ct/report.hpp"
#include "ct/synth/random_scene.hpp"
#include "ct/synth/render.hpp"

int main(int argc, char** argv) {
  if (argc < 4 || std::strcmp(argv[1], "make") != 0) {
    std::fprintf(stderr, "usage: %s make N FILE.raw [COUNT]\n", argv[0]);
    return 2;
  }
  const ct::index_t n = std::atoll(argv[2]);
  const std::string file = argv[3];
  const int count = argc > 4 ? std::atoi(argv[4]) : 240;  // random sequential addition jams at ~245 α = 10 hexapods in 120 mm³
  ct::synth::RandomPackingParams pp;
  pp.volume_shape = {n, n, n};
  pp.voxel_mm = 0.08;
  pp.shape = ct::StarShape::hexapod(3.0, 30.0);
  pp.count = count;
  pp.margin_mm = 0.5;
  pp.seed = 2026;
  const auto scene = ct::synth::random_packing(pp);
  ct::synth::write_scene(file + ".scene.json", scene);
  ct::synth::RenderParams rp;
  rp.coverage_subsamples = 2;
  rp.blur_sigma_vox = 1.0;
  rp.noise_sigma = 0.1 * (rp.particle_level - rp.background_level);
  rp.seed = 7;
  auto w = ct::io::open_writer(file, pp.volume_shape, ct::DType::u16, ct::Spacing::isotropic(pp.voxel_mm),
                               {.fsync = false});
  ct::RunReport rep;
  rep.run("render+write", [&] {
    ct::synth::render_volume(scene, rp, 32, [&](const ct::Volume<std::uint16_t>& slab) {
      w->write(slab);
      if (slab.offset().z % 320 == 0) std::fprintf(stderr, "  slice %lld / %lld\n", (long long)slab.offset().z, (long long)n);
    });
    w->commit();
  });
  fmt::print("{}", rep.table());
  return 0;
}
