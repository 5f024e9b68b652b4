# Plant and scenario tests (sim/).

nmpc_add_test(test_plant
  SOURCES test_plant.cpp
  LIBS tricopter_plant)
target_compile_definitions(test_plant PRIVATE NMPC_CONFIG_DIR="${PROJECT_SOURCE_DIR}/config")
