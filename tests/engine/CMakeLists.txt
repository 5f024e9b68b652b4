# Engine tests (include/nmpc): QP, integrator, RTI.
nmpc_add_test(test_rk4 SOURCES test_rk4.cpp
  LIBS h_nmpc_model l_nmpc_model nmhe_model nmpc_engine nmpc_test_support)
# The same checks without SIMD (EIGEN_DONT_VECTORIZE), the Cortex-M7's layout:
# column-major sensitivities on the pattern (rk4.hpp).
add_executable(test_rk4_scalar test_rk4.cpp)
target_compile_definitions(test_rk4_scalar PRIVATE EIGEN_DONT_VECTORIZE)
target_link_libraries(test_rk4_scalar PRIVATE h_nmpc_model l_nmpc_model nmhe_model nmpc_engine
  nmpc_test_support GTest::gtest_main)
gtest_discover_tests(test_rk4_scalar TEST_PREFIX "Scalar." DISCOVERY_TIMEOUT 60)
nmpc_add_test(test_rti SOURCES test_rti.cpp LIBS h_nmpc_model l_nmpc_model nmpc_engine nmpc_test_support)
# The float controllers against the double ones on nmpc-bench's closed loops.
nmpc_add_test(test_float_controllers SOURCES test_float_controllers.cpp
  LIBS h_nmpc_model l_nmpc_model h_nmpc_float_model l_nmpc_float_model nmpc_engine nmpc_test_support)
# Every solver's construction, steps and QP fallback paths, counted.
nmpc_add_test(test_no_allocation SOURCES test_no_allocation.cpp
  LIBS h_nmpc_model l_nmpc_model h_nmpc_float_model l_nmpc_float_model nmhe_model nmpc_engine nmpc_test_support)
nmpc_add_test(test_c_api SOURCES test_c_api.cpp LIBS h_nmpc_solver l_nmpc_solver nmhe_solver nmpc_test_support)
# The C API's instances in caller-provided memory, from a C program.
enable_language(C)
add_executable(test_c_api_instances test_c_api_instances.c)
target_link_libraries(test_c_api_instances PRIVATE l_nmpc_solver nmhe_solver m)
set_target_properties(test_c_api_instances PROPERTIES C_STANDARD 11 C_STANDARD_REQUIRED ON LINKER_LANGUAGE CXX)
add_test(NAME CApiInstances COMMAND test_c_api_instances)
nmpc_add_test(test_sin_cos SOURCES test_sin_cos.cpp LIBS nmpc_engine)
nmpc_add_test(test_dense_kernels SOURCES test_dense_kernels.cpp LIBS nmpc_engine)
nmpc_add_test(test_packed_lower SOURCES test_packed_lower.cpp LIBS nmpc_engine)
nmpc_add_test(test_shared_workspace SOURCES test_shared_workspace.cpp LIBS nmpc_engine)
nmpc_add_test(test_mehrotra SOURCES test_mehrotra.cpp LIBS nmpc_engine)
nmpc_add_test(test_ocp_qp_ipm SOURCES test_ocp_qp_ipm.cpp LIBS nmpc_engine nmpc_test_support)
nmpc_add_test(test_ocp_qp_active_set SOURCES test_ocp_qp_active_set.cpp LIBS nmpc_engine nmpc_test_support)
nmpc_add_test(test_ocp_qp_forward_riccati SOURCES test_ocp_qp_forward_riccati.cpp
  LIBS nmpc_engine nmpc_test_support)
# Against the Ipopt reference and the CVODE plant: host builds.
if(NMPC_BUILD_HOST_TOOLS)
  # Checked against the hand-written plant.
  nmpc_add_test(test_steady_state SOURCES test_steady_state.cpp
    LIBS h_nmpc_model l_nmpc_model tricopter_allocation tricopter_plant nmpc_test_support)
  target_compile_definitions(test_steady_state PRIVATE NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
  # An estimator with nonlinear sensors that depend on the control (S_k != 0).
  nmpc_generate(NAME pendulum_mhe CONFIG ${CMAKE_CURRENT_SOURCE_DIR}/pendulum_mhe.yaml NO_INSTALL
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/pendulum.yaml)
  nmpc_add_test(test_mhe SOURCES test_mhe.cpp
    LIBS nmhe_model nmhe_reduced_sensors_model pendulum_mhe_model nmpc_engine nmpc_test_support
    nmpc_ipopt_mhe_reference tricopter_plant)
  # A second integrator (explicit Euler) plugged into RtiSolver and MheSolver.
  nmpc_add_test(test_integrator_policy SOURCES test_integrator_policy.cpp
    LIBS h_nmpc_model l_nmpc_model pendulum_mhe_model nmpc_engine nmpc_test_support)
endif()
