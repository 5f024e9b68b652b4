# The shipped problems: one generated model library and one solver with its C
# API (RTI for the controllers, MHE for the estimator) per OCP file.
set(model ${CMAKE_CURRENT_SOURCE_DIR}/tricopter.yaml)
foreach(problem h_nmpc l_nmpc nmhe)
  nmpc_generate(NAME ${problem} CONFIG ${CMAKE_CURRENT_SOURCE_DIR}/${problem}.yaml SOLVER DEPENDS ${model})
endforeach()
