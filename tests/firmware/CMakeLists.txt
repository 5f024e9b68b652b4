# Firmware tests (firmware/): the SITL protocol.
nmpc_add_test(test_sitl_protocol SOURCES test_sitl_protocol.cpp LIBS tricopter_sitl_protocol nmpc_test_support)
