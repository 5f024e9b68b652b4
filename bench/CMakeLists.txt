# The stack meter (stack painting), shared by nmpc-bench and fc-probe.
find_package(Threads REQUIRED)
add_library(nmpc_stack_meter STATIC stack_meter.cpp)
target_include_directories(nmpc_stack_meter PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(nmpc_stack_meter PUBLIC Threads::Threads)

# fc-probe: the flight loop's object sizes and the peak stack of one step over a
# replayed log, as compiled for this build's target (host and cross builds), and
# its instructions per step under callgrind (host). For scripts/firmware-report.sh.
add_executable(fc-probe fc_probe.cpp)
target_link_libraries(fc-probe PRIVATE tricopter_fc_hal tricopter_flight_loop nmpc_stack_meter)

if(NMPC_BUILD_HOST_TOOLS)
  # nmpc-bench: closed-loop timing and memory of the generated solvers (not a test:
  # timings are reported, never asserted).
  find_package(CLI11 REQUIRED)
  add_executable(nmpc-bench nmpc_bench.cpp)
  target_link_libraries(nmpc-bench PRIVATE h_nmpc_solver l_nmpc_solver h_nmpc_float_model l_nmpc_float_model nmpc_ipopt_reference
    nmpc_stack_meter CLI11::CLI11 Threads::Threads)
  target_link_libraries(nmpc-bench PRIVATE nmhe_model nmpc_ipopt_mhe_reference)
  # A sanitized build times nothing: the bench (the largest translation unit)
  # is left to `cmake --build --target nmpc-bench` there.
  if(NMPC_SANITIZE)
    set_target_properties(nmpc-bench PROPERTIES EXCLUDE_FROM_ALL TRUE)
  endif()
endif()

if(CMAKE_CROSSCOMPILING)
  # The firmware report in its quick form (fewer samples, the same keys): sizes,
  # stack, host instructions and replay latencies, then a check that every
  # figure is there, positive and finite. Needs the host build (build/, built
  # before the cross build by scripts/test.sh; the script builds what it lacks).
  # Not run alone: its quick timings are checked for presence, not reported.
  add_test(NAME FirmwareReport.Quick
    COMMAND bash ${PROJECT_SOURCE_DIR}/scripts/firmware-report.sh --quick --check
      --json ${CMAKE_CURRENT_BINARY_DIR}/firmware-report.json)
  set_tests_properties(FirmwareReport.Quick PROPERTIES TIMEOUT 900)
endif()
