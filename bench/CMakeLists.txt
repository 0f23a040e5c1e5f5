# Benchmarks: never part of the test suite. Each bench_<stage>.cpp is one executable; bench/run_*.sh drive the
# side-by-side runs against the peers and write the figures quoted in RESULTS.md.
file(GLOB CT_BENCH_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/bench_*.cpp)
foreach(src ${CT_BENCH_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE ct::ct benchmark::benchmark fmt::fmt OpenMP::OpenMP_CXX)
endforeach()
