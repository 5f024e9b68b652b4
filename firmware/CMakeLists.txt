# The flight computer's program (tricopter-fc), its HAL backends and the SITL
# protocol. Built on the host and cross-compiled for the vehicle
# (cmake --workflow --preset aarch64).
add_subdirectory(protocol)
if(NOT CMAKE_CROSSCOMPILING)
  add_subdirectory(mcu)  # the host's reference of the Cortex-M7 images (firmware/mcu/)
endif()

find_package(Threads REQUIRED)

# CLI11 is header-only in /usr/include. A cross compiler must not get the
# host's /usr/include on its path (it would take the host's C headers), so the
# cross build sees CLI11 through a folder that holds only it.
find_path(NMPC_CLI11_INCLUDE_DIR CLI/CLI.hpp PATHS /usr/include NO_CMAKE_FIND_ROOT_PATH REQUIRED)
add_library(tricopter_fc_cli11 INTERFACE)
if(CMAKE_CROSSCOMPILING)
  set(_only_cli11 ${CMAKE_BINARY_DIR}/host-headers/cli11)
  file(MAKE_DIRECTORY ${_only_cli11})
  file(CREATE_LINK ${NMPC_CLI11_INCLUDE_DIR}/CLI ${_only_cli11}/CLI SYMBOLIC)
  target_include_directories(tricopter_fc_cli11 SYSTEM INTERFACE ${_only_cli11})
else()
  target_include_directories(tricopter_fc_cli11 SYSTEM INTERFACE ${NMPC_CLI11_INCLUDE_DIR})
endif()

# tricopter_fc_hal: the HAL interfaces and backends (sitl over UDP, replay of a log.csv),
# and the split cascade's link to the microcontroller (mcu_link).
add_library(tricopter_fc_hal STATIC hal/clock.cpp hal/sitl_link.cpp hal/replay_source.cpp hal/mcu_link.cpp)
target_include_directories(tricopter_fc_hal PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(tricopter_fc_hal PUBLIC tricopter_flight_loop tricopter_sitl_transport tricopter_serial_link)

# tricopter_fc_app: the loop around FlightLoop (boundary guard, flight log, real-time setup).
add_library(tricopter_fc_app STATIC
  app/boundary_guard.cpp app/flight_computer.cpp app/flight_log.cpp app/realtime.cpp)
target_include_directories(tricopter_fc_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(tricopter_fc_app PUBLIC tricopter_fc_hal Threads::Threads)

add_executable(tricopter-fc app/main.cpp)
target_link_libraries(tricopter-fc PRIVATE tricopter_fc_app tricopter_fc_cli11)
install(TARGETS tricopter-fc RUNTIME DESTINATION bin)
