# Non-template code shared by the simulator and the firmware: control allocation, the cascade flight loop.

# tricopter_flight_loop: allocation and the cascade (NMHE -> H-NMPC -> allocation
# -> L-NMPC), the same code on the host and on the vehicle.
add_library(tricopter_allocation STATIC allocation.cpp)
target_include_directories(tricopter_allocation PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}/include>)
add_library(tricopter_flight_loop STATIC flight_loop.cpp flight_loop_reduced_sensors.cpp flight_loop_float.cpp
  supervisor.cpp)
target_link_libraries(tricopter_flight_loop PUBLIC tricopter_allocation h_nmpc_model l_nmpc_model nmhe_model
  nmhe_reduced_sensors_model h_nmpc_float_model l_nmpc_float_model
  nmpc_engine)
target_compile_options(tricopter_flight_loop PRIVATE -fno-exceptions -fno-rtti)
# scripts/firmware-report.sh reads the flight loop's frame sizes from the cross
# build's own compile: GCC writes flight_loop.cpp.su beside the object.
if(CMAKE_CROSSCOMPILING AND CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
  set_source_files_properties(flight_loop.cpp PROPERTIES COMPILE_OPTIONS -fstack-usage)
endif()
# The float controllers compute in float: a double literal or option mixed into
# their arithmetic promotes it to double (software double on a single-precision
# FPU such as the STM32F7's). -Werror builds (CI) fail on one.
set_source_files_properties(flight_loop_float.cpp PROPERTIES COMPILE_OPTIONS -Wdouble-promotion)
