# Tests mirror the tree: codegen/ (generator), engine/ (include/nmpc), firmware/,
# sim/ (plant; host builds), src/ (allocation, flight loop). A cross build runs
# them under its CMAKE_CROSSCOMPILING_EMULATOR (qemu-aarch64).
if(CMAKE_CROSSCOMPILING)
  # No GoogleTest libraries for the target: build them from the sources Debian's
  # libgtest-dev ships, with the target's compiler (only what the tests link).
  # Third-party code: without the project's warning flags; SYSTEM headers.
  set(NMPC_GTEST_SOURCE_DIR /usr/src/googletest CACHE PATH "GoogleTest sources of the cross build's tests")
  set(BUILD_GMOCK OFF CACHE BOOL "" FORCE)
  set(INSTALL_GTEST OFF CACHE BOOL "" FORCE)
  get_directory_property(_nmpc_compile_options COMPILE_OPTIONS)
  set_directory_properties(PROPERTIES COMPILE_OPTIONS "")
  add_subdirectory(${NMPC_GTEST_SOURCE_DIR} ${CMAKE_CURRENT_BINARY_DIR}/googletest EXCLUDE_FROM_ALL SYSTEM)
  set_directory_properties(PROPERTIES COMPILE_OPTIONS "${_nmpc_compile_options}")
  # (Each static link warns that gtest's --gtest_stream_result_to would need
  # glibc's shared getaddrinfo at run time: an option the tests never use.)
  if(NOT TARGET GTest::gtest)
    add_library(GTest::gtest ALIAS gtest)
    add_library(GTest::gtest_main ALIAS gtest_main)
  endif()
else()
  find_package(GTest REQUIRED)
endif()
include(GoogleTest)

# nmpc_add_test(NAME SOURCES... LIBS ...): one GoogleTest executable registered with CTest.
function(nmpc_add_test name)
  cmake_parse_arguments(T "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest_main)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60)
endfunction()

# Tests that count heap use replace glibc's allocation functions
# (support/glibc_allocation.hpp). A static executable (the cross build's) cannot:
# there the link wraps the named glibc functions instead, so the replacement must
# define __wrap_<name> for each of them.
string(REGEX MATCH "(^| )-static( |$)" NMPC_STATIC_EXECUTABLES "${CMAKE_EXE_LINKER_FLAGS}")
function(nmpc_replace_glibc_allocation target scope)
  target_include_directories(${target} ${scope} ${CMAKE_CURRENT_FUNCTION_LIST_DIR}/support)
  if(NMPC_STATIC_EXECUTABLES)
    target_compile_definitions(${target} ${scope} NMPC_WRAP_GLIBC_ALLOCATION)
    list(TRANSFORM ARGN PREPEND "LINKER:--wrap=")
    target_link_options(${target} ${scope} ${ARGN})
  endif()
endfunction()

# Replaces the global allocation functions to count heap use (allocation_counter.hpp).
add_library(nmpc_test_support STATIC support/allocation_counter.cpp)
target_include_directories(nmpc_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
nmpc_replace_glibc_allocation(nmpc_test_support PUBLIC malloc calloc realloc free)
if(NMPC_STATIC_EXECUTABLES)
  # The wrapped references need the counter's definitions in every test that links it.
  target_link_options(nmpc_test_support PUBLIC LINKER:--undefined=__wrap_malloc)
endif()

add_subdirectory(codegen)
add_subdirectory(engine)
add_subdirectory(firmware)
if(NMPC_BUILD_HOST_TOOLS)
  add_subdirectory(sim)
endif()
add_subdirectory(src)
if(NMPC_FUZZ)
  add_subdirectory(fuzz)
endif()

# cmake --install, then a separate C project links the installed H-NMPC solver
# (with the host's compiler: host builds only).
if(NOT CMAKE_CROSSCOMPILING)
  add_test(NAME InstallAndLink
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/run.sh ${CMAKE_BINARY_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/install)
endif()
