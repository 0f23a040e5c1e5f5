// Links the installed libct and runs a stage: Otsu on a two-level volume must split it.
#include <cstdio>

#include <ct/threshold.hpp>
#include <ct/volume.hpp>

int main() {
  ct::Volume<std::uint16_t> v(ct::Shape{4, 4, 4}, std::uint16_t(1000));
  for (ct::index_t n = 0; n < v.size(); n += 2) v[n] = 20000;
  const auto t = ct::otsu_threshold(v.view());
  std::printf("consumer: otsu threshold %u\n", unsigned(t));
  return t == 1000 ? 0 : 1;
}
