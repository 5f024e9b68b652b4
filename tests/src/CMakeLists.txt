# Flight-loop tests (src/): allocation and the cascade.
nmpc_add_test(test_allocation SOURCES test_allocation.cpp LIBS tricopter_allocation)
nmpc_add_test(test_flight_loop SOURCES test_flight_loop.cpp
  LIBS tricopter_flight_loop tricopter_plant nmpc_test_support)
target_compile_definitions(test_flight_loop PRIVATE NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
