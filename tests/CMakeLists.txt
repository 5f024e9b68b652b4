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

add_subdirectory(codegen)
add_subdirectory(engine)
add_subdirectory(sim)
