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

# The allocation counter (support/allocation_counter.hpp) replaces glibc's
# allocation functions. A static executable (the cross build's) cannot: there
# the link wraps them instead (ld --wrap, NMPC_WRAP_GLIBC_ALLOCATION), and
# --undefined pulls the counter's definitions into every test that links it.
add_library(nmpc_test_support STATIC support/allocation_counter.cpp)
target_include_directories(nmpc_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/support)
string(REGEX MATCH "(^| )-static( |$)" NMPC_STATIC_EXECUTABLES "${CMAKE_EXE_LINKER_FLAGS}")
if(NMPC_STATIC_EXECUTABLES)
  target_compile_definitions(nmpc_test_support PRIVATE NMPC_WRAP_GLIBC_ALLOCATION)
  set(_nmpc_wrapped malloc calloc realloc free memalign posix_memalign aligned_alloc valloc pvalloc)
  list(TRANSFORM _nmpc_wrapped PREPEND "LINKER:--wrap=")
  target_link_options(nmpc_test_support PUBLIC ${_nmpc_wrapped} LINKER:--undefined=__wrap_malloc)
endif()
# Each entry point the counter replaces is counted; other threads are not.
nmpc_add_test(test_allocation_counter SOURCES support/test_allocation_counter.cpp
  LIBS nmpc_test_support Eigen3::Eigen)

add_subdirectory(codegen)
add_subdirectory(engine)
add_subdirectory(firmware)
if(NMPC_BUILD_HOST_TOOLS)
  add_subdirectory(sim)
endif()
add_subdirectory(src)
if(TARGET nmpc-bench AND NOT NMPC_SANITIZE)  # sanitized builds skip the bench (bench/)
  add_subdirectory(bench)
endif()
if(NMPC_FUZZ)
  add_subdirectory(fuzz)
endif()

# cmake --install, then a separate C project links the installed H-NMPC solver
# (with the host's compiler: host builds only).
if(NOT CMAKE_CROSSCOMPILING)
  add_test(NAME InstallAndLink
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install/run.sh ${CMAKE_BINARY_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/install)
endif()
