# Generator tests (codegen/): the generated model functions and the command line.
nmpc_add_test(test_generated_model
  SOURCES test_generated_model.cpp
  LIBS h_nmpc_model l_nmpc_model nmhe_model nmpc_engine nmpc_test_support)

# The command line of the build's own generator (host builds; a cross build's
# generator is a host program that its target tests cannot start).
if(TARGET nmpc-codegen)
  nmpc_add_test(test_codegen_cli SOURCES test_codegen_cli.cpp)
  target_compile_definitions(test_codegen_cli PRIVATE
    NMPC_CODEGEN_EXE="$<TARGET_FILE:nmpc-codegen>"
    NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
  add_dependencies(test_codegen_cli nmpc-codegen)
endif()
