# The shipped problems: one generated model library per OCP file, and an RTI
# solver with its C API per controller.
set(model ${CMAKE_CURRENT_SOURCE_DIR}/tricopter.yaml)
foreach(problem h_nmpc l_nmpc)
  nmpc_generate(NAME ${problem} CONFIG ${CMAKE_CURRENT_SOURCE_DIR}/${problem}.yaml SOLVER DEPENDS ${model})
endforeach()
nmpc_generate(NAME nmhe CONFIG ${CMAKE_CURRENT_SOURCE_DIR}/nmhe.yaml DEPENDS ${model})
