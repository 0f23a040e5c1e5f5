# A separate project that uses an installed libct through find_package — what other analysis tools do.
cmake_minimum_required(VERSION 3.22)
project(ct_consumer LANGUAGES CXX)
# No CMAKE_CXX_STANDARD here: the C++20 the headers need must come with ct::ct (a consumer that sets none builds).
find_package(ct 0.1 REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE ct::ct)
