# One executable per tests/test_<name>.cpp, mirroring libct/ file for file.
find_package(GTest REQUIRED)
include(GoogleTest)
# Peer references (scipy, scikit-image) come from Debian's python3 packages, called by absolute path so
# that a pyenv or venv python on PATH cannot shadow them.
set(CT_PEER_PYTHON /usr/bin/python3 CACHE FILEPATH "Python with Debian's numpy/scipy/skimage for reference results")
file(GLOB CT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
if(NOT CT_MPI)  # mpirun -n 2 ct batch: only when ct is built with MPI
  list(FILTER CT_TEST_SOURCES EXCLUDE REGEX "test_app_batch_mpi\\.cpp$")
endif()
add_library(ct_testutil STATIC ${CMAKE_CURRENT_SOURCE_DIR}/support/testutil.cpp)
target_include_directories(ct_testutil PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
target_link_libraries(ct_testutil PUBLIC ct::ct GTest::gtest OpenMP::OpenMP_CXX fmt::fmt)
target_compile_definitions(ct_testutil PUBLIC
  CT_PEER_PYTHON="${CT_PEER_PYTHON}"
  CT_TEST_SOURCE_DIR="${CMAKE_CURRENT_SOURCE_DIR}"
  CT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  CT_BINARY_DIR="${PROJECT_BINARY_DIR}")
# One precompiled header for every test, made by the first test executable and reused by the others (the same
# flags: a static library's would differ in -fpie): gtest and Eigen are most of a test file's compile time.
set(ct_pch_owner "")
foreach(src ${CT_TEST_SOURCES})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_link_libraries(${name} PRIVATE ct_testutil GTest::gtest_main)
  if(ct_pch_owner STREQUAL "")
    target_precompile_headers(${name} PRIVATE <gtest/gtest.h> <Eigen/Dense> <vector> <string> <random> <cmath>)
    set(ct_pch_owner ${name})
  else()
    target_precompile_headers(${name} REUSE_FROM ${ct_pch_owner})
  endif()
  # Under the sanitizers, UBSan's null and alignment checks are left out of the test bodies: they are 40 % of a test
  # file's compile time (test_contacts.cpp: 40 s with them, 22 s without; 15 s with no sanitizer) and check the
  # tests' own references, not libct's. libct and the apps keep every check (but an inline libct function that a test
  # instantiates out of line may be the copy the dynamic linker binds libct's calls to); ASan instruments the tests too.
  if(CT_SANITIZE)
    target_compile_options(${name} PRIVATE -fno-sanitize=null,alignment)
  endif()
  # Passive OpenMP waiting: spinning threads starve the working one when ctest -j runs tests side by side.
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600 ENVIRONMENT OMP_WAIT_POLICY=PASSIVE)
endforeach()
# Slice pictures: the test decodes the PNGs it wrote (libct itself brings OpenCV's core only).
target_link_libraries(test_slices PRIVATE opencv_imgcodecs)
target_link_libraries(test_app_score PRIVATE opencv_imgcodecs)
# The HDF5 test switches libhdf5's free lists off under ASan, so that each block is allocated where it is used.
target_include_directories(test_io_hdf5 SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS})
target_link_libraries(test_io_hdf5 PRIVATE ${HDF5_C_LIBRARIES})
if(CT_MPI)
  target_compile_definitions(test_app_batch_mpi PRIVATE CT_MPIEXEC="${MPIEXEC_EXECUTABLE}")
  target_compile_definitions(test_app_batch PRIVATE CT_TEST_MPI=1)
endif()
if(CT_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()

# The installed package works for a separate project (find_package(ct), ct::ct).
option(CT_CONSUMER_TEST "Test find_package(ct) from a separate project against an installed tree" ON)
if(CT_CONSUMER_TEST)
  # run.sh checks the programs' output itself (a PASS_REGULAR_EXPRESSION would make CTest ignore the exit code).
  add_test(NAME consumer_find_package
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.sh ${PROJECT_BINARY_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/consumer
                   ${PROJECT_SOURCE_DIR}/examples/analyze_file ${PROJECT_SOURCE_DIR}/data-synthetic/pour-a3.3/volume.raw)
  set_tests_properties(consumer_find_package PROPERTIES TIMEOUT 600)
endif()

# data-synthetic/ regenerates bit for bit from its one command (needs the ct binary and /usr/bin/python3).
option(CT_DATA_TEST "Check that data-synthetic/ regenerates bit for bit" ON)
if(CT_DATA_TEST)
  add_test(NAME data_synthetic_regenerates
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/data_synthetic_check.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
  set_tests_properties(data_synthetic_regenerates PROPERTIES TIMEOUT 600)
endif()

# The independent renderer (tests/peers/independent_render.py, numpy/scipy only) checks itself, and two of its
# scenes with a container less dense than the particles go through ct analyze and ct score.
add_test(NAME independent_render_selftest COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/peers/independent_render.py --selftest)
add_test(NAME independent_scenes_light_container
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/peers/check_containers.py $<TARGET_FILE:ct_app>
                 ${CMAKE_CURRENT_BINARY_DIR}/independent_scenes)
set_tests_properties(independent_scenes_light_container PROPERTIES TIMEOUT 300)
