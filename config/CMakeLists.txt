# The shipped problems: one generated model library and one solver with its C
# API (RTI for the controllers, MHE for the estimator) per OCP file.
set(model ${CMAKE_CURRENT_SOURCE_DIR}/tricopter.yaml)
# Bare metal (firmware/mcu/): the L-NMPC's models only, double and float.
if(CMAKE_SYSTEM_NAME STREQUAL "Generic")
  nmpc_generate(NAME l_nmpc CONFIG ${CMAKE_CURRENT_SOURCE_DIR}/l_nmpc.yaml DEPENDS ${model})
  nmpc_generate(NAME l_nmpc_float CONFIG ${CMAKE_CURRENT_SOURCE_DIR}/l_nmpc.yaml SCALAR float DEPENDS ${model})
  return()
endif()
foreach(problem h_nmpc l_nmpc nmhe)
  nmpc_generate(NAME ${problem} CONFIG ${CMAKE_CURRENT_SOURCE_DIR}/${problem}.yaml SOLVER DEPENDS ${model})
endforeach()
# The controllers in single precision (config/README.md, `scalar`): the same
# OCP files generated with scalar float, for the float flight loop
# (config/square_float.yaml), the bench and the tests.
foreach(problem h_nmpc l_nmpc)
  nmpc_generate(NAME ${problem}_float CONFIG ${CMAKE_CURRENT_SOURCE_DIR}/${problem}.yaml SCALAR float SOLVER
                DEPENDS ${model})
endforeach()
# The estimator with a reduced sensor set (position, attitude, rates; no
# velocity): its model for the tests, the Ipopt check and the simulator.
nmpc_generate(NAME nmhe_reduced_sensors CONFIG ${CMAKE_CURRENT_SOURCE_DIR}/nmhe_reduced_sensors.yaml DEPENDS ${model})
