# Firmware tests (firmware/): the SITL protocol, the boundary guard, the loop
# with the CVODE plant, and tricopter-fc in the loop with tricopter-sim.
nmpc_add_test(test_sitl_protocol SOURCES test_sitl_protocol.cpp LIBS tricopter_sitl_protocol nmpc_test_support)
nmpc_add_test(test_serial_link SOURCES test_serial_link.cpp LIBS tricopter_serial_link nmpc_test_support)
nmpc_add_test(test_boundary_guard SOURCES test_boundary_guard.cpp LIBS tricopter_fc_app)

# sitl_test.py CHECK: tricopter-fc against tricopter-sim over UDP (see its docstring).
find_program(NMPC_TEST_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH NO_CMAKE_FIND_ROOT_PATH)
find_program(NMPC_TEST_PYTHON3 python3 REQUIRED NO_CMAKE_FIND_ROOT_PATH)
set(sitl_test ${CMAKE_CURRENT_SOURCE_DIR}/sitl_test.py)
set(config ${PROJECT_SOURCE_DIR}/config)
if(NOT CMAKE_CROSSCOMPILING AND NMPC_BUILD_HOST_TOOLS)
  nmpc_add_test(test_failsafe_flight SOURCES test_failsafe_flight.cpp LIBS tricopter_fc_app tricopter_plant)
  target_compile_definitions(test_failsafe_flight PRIVATE NMPC_CONFIG_DIR="${config}")
  # realtime checks deadlines against the wall clock: meaningless for instrumented
  # code (~5-10x slower under ASan), so only uninstrumented builds run it.
  set(checks square fuzz kill replay)
  if(NOT NMPC_SANITIZE)
    list(APPEND checks realtime)
  endif()
  foreach(check ${checks})
    add_test(NAME Sitl.native.${check}
      COMMAND ${NMPC_TEST_PYTHON3} ${sitl_test} ${check} --sim $<TARGET_FILE:tricopter-sim>
              --fc $<TARGET_FILE:tricopter-fc> --config ${config} --work ${CMAKE_CURRENT_BINARY_DIR}/sitl-${check})
    set_tests_properties(Sitl.native.${check} PROPERTIES TIMEOUT 600)
  endforeach()
  # The other scheme in the loop too (the default is prepare_then_feedback).
  add_test(NAME Sitl.native.square_feedback_first
    COMMAND ${NMPC_TEST_PYTHON3} ${sitl_test} square --rti-scheme feedback_first --sim $<TARGET_FILE:tricopter-sim>
            --fc $<TARGET_FILE:tricopter-fc> --config ${config} --work ${CMAKE_CURRENT_BINARY_DIR}/sitl-square-ff)
  set_tests_properties(Sitl.native.square_feedback_first PROPERTIES TIMEOUT 600)
  # The wall clock paces it: not beside other tests.
  if(TEST Sitl.native.realtime)
    set_tests_properties(Sitl.native.realtime PROPERTIES RUN_SERIAL TRUE)
  endif()
elseif(CMAKE_CROSSCOMPILING)
  # The target's tricopter-fc under the emulator against the host's simulator
  # (the preset points NMPC_HOST_SIM at the host build's tricopter-sim).
  set(NMPC_HOST_SIM "" CACHE FILEPATH "host tricopter-sim for the SITL tests under emulation")
  if(NMPC_HOST_SIM AND EXISTS "${NMPC_HOST_SIM}")
    string(JOIN " " fc ${CMAKE_CROSSCOMPILING_EMULATOR} $<TARGET_FILE:tricopter-fc>)
    # Emulated, a step takes ~60 times as long: the fuzz test attacks the 6 s hover.
    set(square_args)
    set(fuzz_args --scenario hover.yaml --attack-after 2.0)
    set(kill_args --kill-after 3.0)
    set(replay_args --samples 1500)  # take-off and the first corner of the square
    foreach(check square fuzz kill replay)
      add_test(NAME Sitl.${CMAKE_SYSTEM_PROCESSOR}.${check}
        COMMAND ${NMPC_TEST_PYTHON3} ${sitl_test} ${check} --sim ${NMPC_HOST_SIM} --fc "${fc}" --config ${config}
                --work ${CMAKE_CURRENT_BINARY_DIR}/sitl-${check} ${${check}_args})
      set_tests_properties(Sitl.${CMAKE_SYSTEM_PROCESSOR}.${check} PROPERTIES TIMEOUT 900)
    endforeach()
  else()
    message(STATUS "SITL tests under emulation: off (no host tricopter-sim at '${NMPC_HOST_SIM}': "
                   "build the host first, cmake --preset default && cmake --build build)")
  endif()
endif()
