# nmpc_generate(NAME <name> CONFIG <ocp.yaml> [SCALAR double|float] [SOLVER] [NO_INSTALL] DEPENDS <model.yaml>...)
#
# Runs nmpc-codegen on an OCP file into ${NMPC_GENERATED_DIR}/<name>/ whenever the
# file, the files it depends on or the generator change, and builds
#   <name>_model   the generated model functions (include "<name>_model.hpp")
#   <name>_solver  with SOLVER: the RTI solver (controllers) or the MHE (estimators)
#                  and its C API
#                  (include "<name>_solver.h")
# NO_INSTALL: a problem of the tests only (neither installed nor built portable).
# SCALAR: the file's problem generated as <name> with this scalar (nmpc-codegen
# --name --scalar): a float variant of a config without a copy of it.
# The target `regenerate` reruns the generator for every problem unconditionally.
set(NMPC_GENERATED_DIR ${CMAKE_BINARY_DIR}/generated CACHE PATH "Where nmpc-codegen writes")
if(NOT TARGET regenerate)
  add_custom_target(regenerate COMMENT "Regenerating every problem from config/")
endif()
include(GNUInstallDirs)

# The generator that runs: the build's own nmpc-codegen in a host build. A cross
# build compiles the target's code only, so it builds codegen/ once more as an
# ExternalProject with the host's compiler (cmake/host-codegen/; never the cross
# compiler: the generator links GiNaC, which exists for the host only). Its
# build step runs on every build (a no-op when nothing changed) and declares the
# executable as its byproduct: the generation commands depend on both the step
# (ordering) and the file (an edited generator regenerates every problem).
# NMPC_HOST_CODEGEN (the cortex-m7 preset: the host build's): a host
# nmpc-codegen built elsewhere, used as it is (that build keeps it current).
set(NMPC_HOST_CODEGEN "" CACHE FILEPATH "A host nmpc-codegen to use instead of building one (cross builds)")
if(TARGET nmpc-codegen)
  set(NMPC_CODEGEN_COMMAND $<TARGET_FILE:nmpc-codegen>)
  set(NMPC_CODEGEN_DEPENDS nmpc-codegen)
elseif(NMPC_HOST_CODEGEN)
  if(NOT EXISTS "${NMPC_HOST_CODEGEN}")
    message(FATAL_ERROR "NMPC_HOST_CODEGEN '${NMPC_HOST_CODEGEN}' does not exist: build the host first "
                        "(cmake --preset default && cmake --build build --target nmpc-codegen)")
  endif()
  set(NMPC_CODEGEN_COMMAND ${NMPC_HOST_CODEGEN})
  set(NMPC_CODEGEN_DEPENDS ${NMPC_HOST_CODEGEN})
elseif(NOT TARGET nmpc_host_codegen)
  include(ExternalProject)
  set(NMPC_HOST_CXX_COMPILER c++ CACHE STRING "Host C++ compiler of the cross build's nmpc-codegen")
  set(_nmpc_host_codegen_dir ${CMAKE_BINARY_DIR}/host-codegen)
  set(NMPC_CODEGEN_COMMAND ${_nmpc_host_codegen_dir}/build/codegen/nmpc-codegen)
  ExternalProject_Add(nmpc_host_codegen
    SOURCE_DIR ${PROJECT_SOURCE_DIR}/cmake/host-codegen
    PREFIX ${_nmpc_host_codegen_dir}
    BINARY_DIR ${_nmpc_host_codegen_dir}/build
    # An empty toolchain file: neither the preset's nor CMAKE_TOOLCHAIN_FILE or
    # CXX from the environment may turn the generator into an aarch64 program.
    CMAKE_ARGS
      -DCMAKE_TOOLCHAIN_FILE=
      -DCMAKE_CXX_COMPILER=${NMPC_HOST_CXX_COMPILER}
      -DCMAKE_BUILD_TYPE=Release
      -DNMPC_SOURCE_DIR=${PROJECT_SOURCE_DIR}
      -DNMPC_WERROR=${NMPC_WERROR}
    BUILD_ALWAYS ON
    BUILD_BYPRODUCTS ${NMPC_CODEGEN_COMMAND}
    INSTALL_COMMAND "")
  set(NMPC_CODEGEN_DEPENDS nmpc_host_codegen ${NMPC_CODEGEN_COMMAND})
endif()

function(nmpc_generate)
  cmake_parse_arguments(G "SOLVER;NO_INSTALL" "NAME;CONFIG;SCALAR" "DEPENDS" ${ARGN})
  set(out ${NMPC_GENERATED_DIR}/${G_NAME})
  set(model_sources ${out}/${G_NAME}_model.hpp ${out}/${G_NAME}_model.cpp)
  set(outputs ${model_sources})
  if(G_SOLVER)
    set(solver_sources ${out}/${G_NAME}_solver.h ${out}/${G_NAME}_solver.cpp)
    list(APPEND outputs ${solver_sources})
  endif()
  set(command ${NMPC_CODEGEN_COMMAND} ${G_CONFIG} -o ${out})
  if(G_SCALAR)  # a variant of the file's problem: its own name, this scalar
    list(APPEND command --name ${G_NAME} --scalar ${G_SCALAR})
  endif()
  if(NMPC_LSAN_OPTIONS AND TARGET nmpc-codegen)  # a sanitized generator (CMakeLists.txt)
    set(command ${CMAKE_COMMAND} -E env LSAN_OPTIONS=${NMPC_LSAN_OPTIONS} ${command})
  endif()
  add_custom_command(
    OUTPUT ${outputs}
    COMMAND ${command}
    DEPENDS ${NMPC_CODEGEN_DEPENDS} ${G_CONFIG} ${G_DEPENDS}
    COMMENT "nmpc-codegen ${G_CONFIG}"
    VERBATIM)
  add_custom_target(regenerate_${G_NAME} COMMAND ${command} DEPENDS ${NMPC_CODEGEN_DEPENDS} VERBATIM)
  add_dependencies(regenerate regenerate_${G_NAME})

  _nmpc_generated_libraries(${G_NAME} "" ${G_SOLVER})
  if(G_NO_INSTALL)
    return()
  endif()
  # The installed libraries are portable: with NMPC_NATIVE_ARCH the in-tree ones
  # (bench, simulator, tests, firmware) are compiled for this CPU, so the
  # installed ones are a second build of the same sources without it.
  set(installed_suffix "")
  if(NMPC_NATIVE_ARCH)
    set(installed_suffix _portable)
    _nmpc_generated_libraries(${G_NAME} ${installed_suffix} ${G_SOLVER})
  endif()
  install(TARGETS ${G_NAME}_model${installed_suffix} EXPORT nmpc-targets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
  install(FILES ${out}/${G_NAME}_model.hpp DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/${G_NAME})
  if(G_SOLVER)
    install(TARGETS ${G_NAME}_solver${installed_suffix} EXPORT nmpc-targets ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR})
    install(FILES ${out}/${G_NAME}_solver.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/${G_NAME})
  endif()
endfunction()

# The model library <name>_model<suffix> of generated problem <name> and, with
# `solver` true, <name>_solver<suffix>. A non-empty suffix makes the portable
# copies for installation: no -march=native (NMPC_PORTABLE), exported and named
# as the plain ones, their archives in portable/.
function(_nmpc_generated_libraries name suffix solver)
  set(out ${NMPC_GENERATED_DIR}/${name})
  set(model ${name}_model${suffix})
  add_library(${model} STATIC ${out}/${name}_model.hpp ${out}/${name}_model.cpp)
  target_include_directories(${model} PUBLIC
    $<BUILD_INTERFACE:${out}> $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}/${name}>)
  # The double models' state-dependent sin and cos: nmpc/sin_cos.hpp.
  target_link_libraries(${model} PRIVATE nmpc_engine)
  # Generated code is straight-line arithmetic: no exceptions, no RTTI, no heap.
  target_compile_options(${model} PRIVATE -fno-exceptions -fno-rtti)
  set_target_properties(${model} PROPERTIES POSITION_INDEPENDENT_CODE ON)
  # A sanitized build's archives reference the sanitizers' runtime: the installed
  # package says so (the solvers link the model), and a consumer's link brings it
  # in (tests/install) whatever flags the consumer compiles its own code with.
  target_link_options(${model} INTERFACE $<INSTALL_INTERFACE:${NMPC_SANITIZER_LINK_OPTIONS}>)
  set(targets ${model})
  if(solver)
    set(solver_target ${name}_solver${suffix})
    add_library(${solver_target} STATIC ${out}/${name}_solver.h ${out}/${name}_solver.cpp)
    target_link_libraries(${solver_target} PUBLIC ${model} nmpc_engine)
    target_compile_options(${solver_target} PRIVATE -fno-exceptions -fno-rtti)
    set_target_properties(${solver_target} PROPERTIES POSITION_INDEPENDENT_CODE ON)
    list(APPEND targets ${solver_target})
  endif()
  if(suffix)
    foreach(t IN LISTS targets)
      string(REPLACE "${suffix}" "" plain ${t})
      set_target_properties(${t} PROPERTIES NMPC_PORTABLE ON EXPORT_NAME ${plain} OUTPUT_NAME ${plain}
        ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/portable)
    endforeach()
  endif()
endfunction()
