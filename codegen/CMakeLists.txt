# nmpc-codegen: config/*.yaml -> generated model sources (host tool; links GiNaC, GPL).
find_package(PkgConfig REQUIRED)
pkg_check_modules(GINAC REQUIRED IMPORTED_TARGET ginac)
find_package(yaml-cpp REQUIRED)
find_package(CLI11 REQUIRED)

# ocp_file (read, validate), symbolic (GiNaC), printer (canonical C++ with CSE),
# emit_model / emit_c_api (the files), output_set (written as a set).
add_library(nmpc_codegen_lib STATIC ocp_file.cpp symbolic.cpp printer.cpp emit_model.cpp emit_c_api.cpp
  output_set.cpp)
target_include_directories(nmpc_codegen_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(nmpc_codegen_lib PUBLIC PkgConfig::GINAC yaml-cpp)

add_executable(nmpc-codegen main.cpp)
target_link_libraries(nmpc-codegen PRIVATE nmpc_codegen_lib CLI11::CLI11)
install(TARGETS nmpc-codegen RUNTIME DESTINATION bin)
