# SITL UDP protocol (sitl_protocol.hpp): encoding and validation of the datagrams
# between tricopter-sim --sitl and tricopter-fc --sitl. Built for the host and
# cross-compiled into the firmware: no exceptions, no RTTI, no heap.
add_library(tricopter_sitl_protocol STATIC sitl_protocol.cpp)
target_include_directories(tricopter_sitl_protocol PUBLIC ${PROJECT_SOURCE_DIR}/firmware
  ${PROJECT_SOURCE_DIR}/include)  # nmpc/sample_stats.hpp, nmpc/clock.hpp
target_compile_features(tricopter_sitl_protocol PUBLIC cxx_std_17)
target_compile_options(tricopter_sitl_protocol PRIVATE -fno-exceptions -fno-rtti)

# The loopback UDP socket both ends of the SITL link use (POSIX).
add_library(tricopter_sitl_transport STATIC udp_socket.cpp)
target_link_libraries(tricopter_sitl_transport PUBLIC tricopter_sitl_protocol)

# The split cascade's serial link (serial_frame.hpp, low_level_messages.hpp):
# framing and the two messages, shared with the Cortex-M7 image (firmware/mcu/).
add_library(tricopter_serial_link STATIC serial_frame.cpp low_level_messages.cpp)
target_link_libraries(tricopter_serial_link PUBLIC tricopter_sitl_protocol)
target_compile_options(tricopter_serial_link PRIVATE -fno-exceptions -fno-rtti)
