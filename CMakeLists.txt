cmake_minimum_required(VERSION 3.22)
project(ct VERSION 0.1.0 DESCRIPTION "libct: X-ray micro-CT analysis of granular packings" LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(CT_BUILD_TESTS "Build the test suite" ON)
option(CT_BUILD_BENCH "Build the benchmarks" ON)
option(CT_BUILD_FUZZ "Build the libFuzzer targets (needs clang)" OFF)
option(CT_SANITIZE "Build with AddressSanitizer + UndefinedBehaviorSanitizer" OFF)
option(CT_MPI "ct batch shares its scans between the processes of mpirun (Open MPI)" OFF)
# The library and the ct program compile as unity batches (8 / 7 sources each): the headers they share (Eigen, fmt,
# nlohmann-json, CLI11) are parsed and instantiated once per batch, not per file, which halves their build under the
# sanitizers (ct_app 163 s → 67 s). A file-local name must then be unique across the files of a batch.
option(CT_UNITY_BUILD "Compile libct and ct in unity batches" ON)

if(CT_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=undefined)
  add_link_options(-fsanitize=address,undefined)
endif()

include(GNUInstallDirs)
list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)

# Every dependency is a Debian package (see setup.sh); each has one job, written beside it.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)                      # geometry, fits, eigen-decompositions
find_package(OpenMP REQUIRED)                                     # parallel loops
find_package(HDF5 REQUIRED COMPONENTS C)                          # volumes and results
find_package(TIFF REQUIRED)                                       # multi-page / BigTIFF stacks
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)   # 2D image I/O, slice pictures
find_package(nlohmann_json 3 REQUIRED)                            # JSON sidecars, reports
find_package(fmt REQUIRED)                                        # formatting of messages and tables
find_package(CLI11 REQUIRED)                                      # command-line parsing (apps only)
if(CT_MPI)
  find_package(MPI REQUIRED COMPONENTS C)                         # ct batch over the ranks of mpirun (app only)
endif()

add_subdirectory(libct)
add_subdirectory(apps)

if(CT_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(CT_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
