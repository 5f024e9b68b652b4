# Tests mirror the tree: codegen/ (generator), engine/ (include/nmpc), sim/ (plant).
find_package(GTest REQUIRED)
include(GoogleTest)

# nmpc_add_test(NAME SOURCES... LIBS ...): one GoogleTest executable registered with CTest.
function(nmpc_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

# Replaces the global allocation functions to count heap use (allocation_counter.hpp).
add_library(nmpc_test_support STATIC support/allocation_counter.cpp)
target_include_directories(nmpc_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)

add_subdirectory(codegen)
add_subdirectory(engine)
add_subdirectory(sim)
add_subdirectory(src)

# cmake --install, then a separate C project links the installed H-NMPC solver.
add_test(NAME InstallAndLink
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/run.sh ${CMAKE_BINARY_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/install)
