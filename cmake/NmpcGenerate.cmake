# nmpc_generate(NAME <name> CONFIG <ocp.yaml> [SOLVER] DEPENDS <model.yaml>...)
#
# Runs nmpc-codegen on an OCP file into ${NMPC_GENERATED_DIR}/<name>/ whenever the
# file, the files it depends on or the generator change, and builds
#   <name>_model   the generated model functions (include "<name>_model.hpp")
#   <name>_solver  with SOLVER: the RTI solver (controllers) or the MHE (estimators)
#                  and its C API
#                  (include "<name>_solver.h")
# The target `regenerate` reruns the generator for every problem unconditionally.
set(NMPC_GENERATED_DIR ${CMAKE_BINARY_DIR}/generated CACHE PATH "Where nmpc-codegen writes")
if(NOT TARGET regenerate)
  add_custom_target(regenerate COMMENT "Regenerating every problem from config/")
endif()
include(GNUInstallDirs)

function(nmpc_generate)
  cmake_parse_arguments(G "SOLVER" "NAME;CONFIG" "DEPENDS" ${ARGN})
  set(out ${NMPC_GENERATED_DIR}/${G_NAME})
  set(model_sources ${out}/${G_NAME}_model.hpp ${out}/${G_NAME}_model.cpp)
  set(outputs ${model_sources})
  if(G_SOLVER)
    set(solver_sources ${out}/${G_NAME}_solver.h ${out}/${G_NAME}_solver.cpp)
    list(APPEND outputs ${solver_sources})
  endif()
  set(command $<TARGET_FILE:nmpc-codegen> ${G_CONFIG} -o ${out})
  add_custom_command(
    OUTPUT ${outputs}
    COMMAND ${command}
    DEPENDS nmpc-codegen ${G_CONFIG} ${G_DEPENDS}
    COMMENT "nmpc-codegen ${G_CONFIG}"
    VERBATIM)
  add_custom_target(regenerate_${G_NAME} COMMAND ${command} DEPENDS nmpc-codegen VERBATIM)
  add_dependencies(regenerate regenerate_${G_NAME})

  add_library(${G_NAME}_model STATIC ${model_sources})
  target_include_directories(${G_NAME}_model PUBLIC
    $<BUILD_INTERFACE:${out}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/${G_NAME}>)
  # Generated code is straight-line arithmetic: no exceptions, no RTTI, no heap.
  target_compile_options(${G_NAME}_model PRIVATE -fno-exceptions -fno-rtti)
  set_target_properties(${G_NAME}_model PROPERTIES POSITION_INDEPENDENT_CODE ON)
  install(TARGETS ${G_NAME}_model EXPORT nmpc-targets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(FILES ${out}/${G_NAME}_model.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/${G_NAME})

  if(G_SOLVER)
    add_library(${G_NAME}_solver STATIC ${solver_sources})
    target_link_libraries(${G_NAME}_solver PUBLIC ${G_NAME}_model nmpc_engine)
    target_compile_options(${G_NAME}_solver PRIVATE -fno-exceptions -fno-rtti)
    set_target_properties(${G_NAME}_solver PROPERTIES POSITION_INDEPENDENT_CODE ON)
    install(TARGETS ${G_NAME}_solver EXPORT nmpc-targets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
    install(FILES ${out}/${G_NAME}_solver.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/${G_NAME})
  endif()
endfunction()
