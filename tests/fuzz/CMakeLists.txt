# libFuzzer targets (NMPC_FUZZ, the fuzz preset: clang, AddressSanitizer and
# UBSan on everything they link). Each target <t> has
#   <t>/seeds/        a small checked-in corpus (valid and nearly valid inputs)
#   <t>/regressions/  every input that ever crashed it, checked in once fixed
# and two tests, label fuzz:
#   fuzz.<t>.replay   runs every seed and regression once
#   fuzz.<t>          fuzzes for $NMPC_FUZZ_SECONDS (environment, default 60
#                     s); new inputs go to the
#                     scratch corpus build-fuzz/tests/fuzz/corpus/<t>/ (named
#                     first: libFuzzer writes into its first folder only) and
#                     a crashing input to build-fuzz/tests/fuzz/artifacts/<t>/.
add_custom_target(fuzz)

function(nmpc_add_fuzzer name)
  cmake_parse_arguments(F "" "" "SOURCES;LIBS;DEFINITIONS" ${ARGN})
  add_executable(${name} ${F_SOURCES})
  target_link_libraries(${name} PRIVATE ${F_LIBS})
  target_compile_definitions(${name} PRIVATE ${F_DEFINITIONS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(fuzz ${name})

  set(inputs ${CMAKE_CURRENT_SOURCE_DIR}/${name}/seeds)
  if(IS_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/${name}/regressions)
    list(APPEND inputs ${CMAKE_CURRENT_SOURCE_DIR}/${name}/regressions)
  endif()
  set(corpus ${CMAKE_CURRENT_BINARY_DIR}/corpus/${name})
  set(artifacts ${CMAKE_CURRENT_BINARY_DIR}/artifacts/${name})
  file(MAKE_DIRECTORY ${corpus} ${artifacts})
  # -runs=0: load (and so run) every input once, fuzz nothing.
  add_test(NAME fuzz.${name}.replay COMMAND ${name} -runs=0 ${inputs})
  # The time is read when the test runs, so that it needs no reconfigure.
  add_test(NAME fuzz.${name}
    COMMAND sh -c "exec \"$0\" -max_total_time=\"\${NMPC_FUZZ_SECONDS:-60}\" \"$@\""
      $<TARGET_FILE:${name}> -timeout=10 -print_final_stats=1 -artifact_prefix=${artifacts}/
      ${corpus} ${inputs})
  set_tests_properties(fuzz.${name}.replay fuzz.${name} PROPERTIES LABELS fuzz)
  # Above any NMPC_FUZZ_SECONDS CI uses; ctest's default (1500 s) would be too.
  set_tests_properties(fuzz.${name} PROPERTIES TIMEOUT 3600)
endfunction()

nmpc_add_fuzzer(fuzz_ocp SOURCES fuzz_ocp.cpp LIBS nmpc_codegen_lib)
nmpc_add_fuzzer(fuzz_scenario SOURCES fuzz_scenario.cpp LIBS tricopter_scenario)
foreach(solver h_nmpc l_nmpc)
  nmpc_add_fuzzer(fuzz_${solver}_c_api SOURCES fuzz_rti_c_api.cpp LIBS ${solver}_solver
    DEFINITIONS NMPC_FUZZ_SOLVER=${solver})
endforeach()
nmpc_add_fuzzer(fuzz_nmhe_c_api SOURCES fuzz_nmhe_c_api.cpp LIBS nmhe_solver)
