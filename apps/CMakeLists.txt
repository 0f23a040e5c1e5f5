# Thin command-line programs: parse, call the library, print. No algorithms here.
file(GLOB CT_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ct/*.cpp)
add_executable(ct_app ${CT_APP_SOURCES})
set_target_properties(ct_app PROPERTIES OUTPUT_NAME ct)
target_link_libraries(ct_app PRIVATE ct::ct CLI11::CLI11 fmt::fmt)
install(TARGETS ct_app RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
