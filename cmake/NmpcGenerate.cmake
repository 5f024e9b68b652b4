# nmpc_generate(NAME <name> CONFIG <ocp.yaml> DEPENDS <model.yaml>...)
#
# Runs nmpc-codegen on an OCP file into ${NMPC_GENERATED_DIR}/<name>/ whenever the
# file, the files it depends on or the generator change, and builds the result as
# the static library <name>_model (include "<name>_model.hpp").
# The target `regenerate` reruns the generator for every problem unconditionally.
set(NMPC_GENERATED_DIR ${CMAKE_BINARY_DIR}/generated CACHE PATH "Where nmpc-codegen writes")
if(NOT TARGET regenerate)
  add_custom_target(regenerate COMMENT "Regenerating every problem from config/")
endif()

function(nmpc_generate)
  cmake_parse_arguments(G "" "NAME;CONFIG" "DEPENDS" ${ARGN})
  set(out ${NMPC_GENERATED_DIR}/${G_NAME})
  set(sources ${out}/${G_NAME}_model.hpp ${out}/${G_NAME}_model.cpp)
  set(command $<TARGET_FILE:nmpc-codegen> ${G_CONFIG} -o ${out})
  add_custom_command(
    OUTPUT ${sources}
    COMMAND ${command}
    DEPENDS nmpc-codegen ${G_CONFIG} ${G_DEPENDS}
    COMMENT "nmpc-codegen ${G_CONFIG}"
    VERBATIM)
  add_custom_target(regenerate_${G_NAME} COMMAND ${command} DEPENDS nmpc-codegen VERBATIM)
  add_dependencies(regenerate regenerate_${G_NAME})

  add_library(${G_NAME}_model STATIC ${sources})
  target_include_directories(${G_NAME}_model PUBLIC $<BUILD_INTERFACE:${out}>)
  # Generated code is straight-line arithmetic: no exceptions, no RTTI, no heap.
  target_compile_options(${G_NAME}_model PRIVATE -fno-exceptions -fno-rtti)
  set_target_properties(${G_NAME}_model PROPERTIES POSITION_INDEPENDENT_CODE ON)
endfunction()
