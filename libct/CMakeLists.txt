# The library: one algorithm per file pair, include/ct/<name>.hpp + src/<name>.cpp.
file(GLOB_RECURSE CT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
file(GLOB_RECURSE CT_HEADERS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/include/ct/*.hpp)

add_library(ct SHARED ${CT_SOURCES} ${CT_HEADERS})
add_library(ct::ct ALIAS ct)
if(CT_UNITY_BUILD)
  set_target_properties(ct PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE 8)
endif()
set_target_properties(ct PROPERTIES VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}
                                    OUTPUT_NAME ct EXPORT_NAME ct)
target_include_directories(ct PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_options(ct PRIVATE -Wall -Wextra -Wpedantic)
# The public headers need C++20 (defaulted operator==, std::span): the exported target carries it to consumers.
target_compile_features(ct PUBLIC cxx_std_20)
# Public headers use Eigen types, nlohmann::json and OpenCV's core (cv::Mat, the slice pictures of ct/slices.hpp);
# everything else stays private to the shared library.
target_link_libraries(ct
  PUBLIC Eigen3::Eigen nlohmann_json::nlohmann_json opencv_core
  PRIVATE OpenMP::OpenMP_CXX fmt::fmt ${TIFF_LIBRARIES} ${HDF5_C_LIBRARIES} ${OpenCV_LIBS})
target_include_directories(ct SYSTEM PRIVATE ${HDF5_C_INCLUDE_DIRS} ${TIFF_INCLUDE_DIRS} ${OpenCV_INCLUDE_DIRS})
target_compile_definitions(ct PRIVATE ${HDF5_C_DEFINITIONS} CT_VERSION="${PROJECT_VERSION}")

include(CMakePackageConfigHelpers)
install(TARGETS ct EXPORT ctTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY include/ct DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT ctTargets NAMESPACE ct:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ct)
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/ctConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/ctConfig.cmake INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ct)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/ctConfigVersion.cmake
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMajorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/ctConfig.cmake ${CMAKE_CURRENT_BINARY_DIR}/ctConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/ct)
