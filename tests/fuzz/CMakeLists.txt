# libFuzzer targets, one per reader; not part of the test suite nor of CI. See README.md for the commands.
# They need clang:   CC=clang CXX=clang++ cmake -S . -B build-fuzz -G Ninja -DCT_BUILD_FUZZ=ON
# The volume I/O sources are compiled straight into each target with -fsanitize=fuzzer-no-link,address,undefined
# (coverage-instrumented and checked), so the library itself needs no special build. libtiff, libhdf5, fmt are the
# system's (not instrumented: a fault inside them shows as a crash, not as coverage).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(WARNING "CT_BUILD_FUZZ needs clang (CC=clang CXX=clang++ cmake ...): the fuzz targets are not built")
  return()
endif()

set(CT_FUZZ_IO_SOURCES
  ${PROJECT_SOURCE_DIR}/libct/src/volume.cpp
  ${PROJECT_SOURCE_DIR}/libct/src/io/atomic_file.cpp
  ${PROJECT_SOURCE_DIR}/libct/src/io/reader.cpp
  ${PROJECT_SOURCE_DIR}/libct/src/io/raw_json.cpp
  ${PROJECT_SOURCE_DIR}/libct/src/io/tiff.cpp
  ${PROJECT_SOURCE_DIR}/libct/src/io/hdf5.cpp
  ${PROJECT_SOURCE_DIR}/libct/src/io/nikon.cpp)
set(CT_FUZZ_FLAGS -fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                  -fno-omit-frame-pointer -g -O1)

add_library(ct_fuzz_io STATIC ${CT_FUZZ_IO_SOURCES})
target_include_directories(ct_fuzz_io PUBLIC ${PROJECT_SOURCE_DIR}/libct/include)
target_include_directories(ct_fuzz_io SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS} ${TIFF_INCLUDE_DIRS})
target_compile_definitions(ct_fuzz_io PRIVATE ${HDF5_C_DEFINITIONS})
target_compile_options(ct_fuzz_io PRIVATE ${CT_FUZZ_FLAGS})
target_link_libraries(ct_fuzz_io PUBLIC nlohmann_json::nlohmann_json fmt::fmt ${TIFF_LIBRARIES} ${HDF5_C_LIBRARIES})

foreach(name raw_json tiff hdf5 nikon)
  add_executable(fuzz_${name} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_${name}.cpp)
  target_compile_options(fuzz_${name} PRIVATE ${CT_FUZZ_FLAGS})
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(fuzz_${name} PRIVATE ct_fuzz_io)
endforeach()
add_custom_target(fuzz_all DEPENDS fuzz_raw_json fuzz_tiff fuzz_hdf5 fuzz_nikon)
