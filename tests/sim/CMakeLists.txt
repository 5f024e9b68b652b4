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

# Issue #10: the scenario file's fault, mismatch and acceptance keys; every
# scenario of config/scenarios/ against its acceptance; logs that survive a kill.
nmpc_add_test(test_scenario_file SOURCES test_scenario_file.cpp LIBS tricopter_scenario)
target_compile_definitions(test_scenario_file PRIVATE NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
nmpc_add_test(test_fault_scenarios SOURCES test_fault_scenarios.cpp LIBS tricopter_scenario)
target_compile_definitions(test_fault_scenarios PRIVATE NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
nmpc_add_test(test_sim_logs SOURCES test_sim_logs.cpp)
target_compile_definitions(test_sim_logs PRIVATE NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config"
  NMPC_TRICOPTER_SIM="$<TARGET_FILE:tricopter-sim>")
add_dependencies(test_sim_logs tricopter-sim)

# Issue #10 sections 3 and 4: Monte Carlo campaigns (tricopter-mc). The 20-run
# square campaign flies 20 x 60 s on both cores (about 1-2 min); sanitized, a run
# is ~10x slower and 4 runs exercise the same code (the campaign is the host test's).
nmpc_add_test(test_monte_carlo SOURCES test_monte_carlo.cpp LIBS tricopter_monte_carlo yaml-cpp)
if(NMPC_SANITIZE)
  set(mc_test_runs 4)
else()
  set(mc_test_runs 20)
endif()
target_compile_definitions(test_monte_carlo PRIVATE NMPC_MC_TEST_RUNS=${mc_test_runs}
  NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config"
  TRICOPTER_MC="$<TARGET_FILE:tricopter-mc>")
add_dependencies(test_monte_carlo tricopter-mc)
# A real single-node Slurm (slurmctld, slurmd, munged on localhost, started and
# stopped by the test): an 8-run campaign as a job array and its merge, equal to
# the local campaign. Skipped (77) only where the daemons cannot start.
add_test(NAME MonteCarlo.slurm
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_slurm_campaign.sh $<TARGET_FILE:tricopter-mc>
    ${PROJECT_SOURCE_DIR}/config/hover.yaml)
set_tests_properties(MonteCarlo.slurm PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600)
