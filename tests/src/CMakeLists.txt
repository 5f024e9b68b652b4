# Flight-loop tests (src/): allocation and the cascade.
nmpc_add_test(test_allocation SOURCES test_allocation.cpp LIBS tricopter_allocation)
