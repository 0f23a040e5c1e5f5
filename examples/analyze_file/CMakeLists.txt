# An analysis tool of your own on top of an installed libct: find_package(ct) gives the target ct::ct with its
# include path and its dependencies (Eigen, OpenMP, HDF5, TIFF, OpenCV, nlohmann-json, fmt).
#   cmake -S examples/analyze_file -B /tmp/ex -DCMAKE_PREFIX_PATH=<libct install prefix> && cmake --build /tmp/ex
cmake_minimum_required(VERSION 3.22)
project(analyze_file LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(ct 0.1 REQUIRED)
add_executable(analyze_file main.cpp)
target_link_libraries(analyze_file PRIVATE ct::ct)
