# Flight-loop tests (src/): allocation and the cascade.
nmpc_add_test(test_allocation SOURCES test_allocation.cpp LIBS tricopter_allocation)
# Against the CVODE plant: host builds.
if(NMPC_BUILD_HOST_TOOLS)
  nmpc_add_test(test_flight_loop SOURCES test_flight_loop.cpp
    LIBS tricopter_flight_loop tricopter_plant nmpc_test_support)
  target_compile_definitions(test_flight_loop PRIVATE NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
  nmpc_add_test(test_supervisor SOURCES test_supervisor.cpp
    LIBS tricopter_flight_loop tricopter_plant nmpc_test_support)
  target_compile_definitions(test_supervisor PRIVATE NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
endif()

# Link-time proof (host and cross builds, with the target's nm): the static
# libraries the flight loop is made of reference no heap function and no
# exception machinery (check_no_heap_symbols.sh lists what it refuses).
# Not in sanitized builds: the instrumentation itself references the runtime's
# heap functions (ASan at -O1 leaves a `free` in flight_loop.cpp.o); the
# property is the shipped code's, checked by the normal host and cross builds.
if(NOT NMPC_SANITIZE)
  add_test(NAME FlightLoopLinksNoHeapNoExceptions
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/check_no_heap_symbols.sh ${CMAKE_NM}
      $<TARGET_FILE:tricopter_flight_loop> $<TARGET_FILE:tricopter_allocation>
      $<TARGET_FILE:h_nmpc_model> $<TARGET_FILE:l_nmpc_model> $<TARGET_FILE:nmhe_model>)
endif()
