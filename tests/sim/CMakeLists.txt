# Plant and scenario tests (sim/).

nmpc_add_test(test_plant
  SOURCES test_plant.cpp
  LIBS tricopter_plant)
target_compile_definitions(test_plant PRIVATE NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")

nmpc_add_test(test_ipopt_reference
  SOURCES test_ipopt_reference.cpp
  LIBS nmpc_ipopt_reference h_nmpc_model l_nmpc_model)

# Issue #5 acceptance: the full 60 s square scenario, twice (determinism).
nmpc_add_test(test_square_scenario SOURCES test_square_scenario.cpp LIBS tricopter_scenario)
target_compile_definitions(test_square_scenario PRIVATE NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")

# Issue #3: RTI iterated to convergence against Ipopt on the same NLP.
nmpc_add_test(test_rti_vs_ipopt SOURCES test_rti_vs_ipopt.cpp
  LIBS nmpc_ipopt_reference h_nmpc_model l_nmpc_model)
