# Host simulator: CVODE plant, noise, scenario runner (tricopter-sim), report and plots.

find_package(SUNDIALS 6.4 REQUIRED COMPONENTS
  cvode nvecserial sunlinsoldense sunmatrixdense sunnonlinsolfixedpoint)
find_package(yaml-cpp REQUIRED)
if(NOT TARGET Eigen3::Eigen)
  find_package(Eigen3 3.4 REQUIRED NO_MODULE)
endif()

# tricopter_plant: the hand-written truth model (tricopter_dynamics), its YAML loader,
# the CVODE plant (ground contact, saturation, disturbance) and the Gaussian noise source.
# Include as "sim/plant.hpp" / "sim/tricopter_dynamics.hpp" (project root on the path).
add_library(tricopter_plant STATIC
  tricopter_dynamics.cpp
  plant.cpp)
target_include_directories(tricopter_plant PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/..>)
target_compile_features(tricopter_plant PUBLIC cxx_std_17)
target_link_libraries(tricopter_plant
  PUBLIC
    Eigen3::Eigen
  PRIVATE
    yaml-cpp
    SUNDIALS::cvode
    SUNDIALS::nvecserial
    SUNDIALS::sunlinsoldense
    SUNDIALS::sunmatrixdense
    SUNDIALS::sunnonlinsolfixedpoint)

# nmpc_ipopt_reference: header-only Ipopt solver of the multiple-shooting NMPC NLP
# (sim/ipopt_reference.hpp), the reference the RTI solver is checked against; with
# sim/ipopt_driver.hpp, the options and solve machinery both Ipopt references share.
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
# Ipopt's headers trip -Wextra/-Wpedantic: mark them as system headers for consumers.
set_property(TARGET PkgConfig::IPOPT APPEND PROPERTY
  INTERFACE_SYSTEM_INCLUDE_DIRECTORIES ${IPOPT_INCLUDE_DIRS})
add_library(nmpc_ipopt_reference INTERFACE)
target_include_directories(nmpc_ipopt_reference INTERFACE
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/..>)
target_compile_features(nmpc_ipopt_reference INTERFACE cxx_std_17)
target_link_libraries(nmpc_ipopt_reference INTERFACE nmpc_engine PkgConfig::IPOPT)

# The scenario runner (library, so that the acceptance test runs it in-process)
# and tricopter-sim.
find_package(CLI11 REQUIRED)
add_library(tricopter_scenario STATIC scenario.cpp scenario_runner.cpp sitl_client.cpp)
target_link_libraries(tricopter_scenario PUBLIC tricopter_plant tricopter_flight_loop tricopter_sitl_transport
  PRIVATE yaml-cpp)
add_executable(tricopter-sim tricopter_sim.cpp)
target_link_libraries(tricopter-sim PRIVATE tricopter_scenario CLI11::CLI11)
# Debian's python3 first: that is where apt installs python3-matplotlib (a
# python3 earlier on PATH, e.g. pyenv's, may not have it).
find_program(NMPC_PYTHON3 python3 PATHS /usr/bin NO_DEFAULT_PATH)
find_program(NMPC_PYTHON3 python3 REQUIRED)
target_compile_definitions(tricopter-sim PRIVATE
  NMPC_PYTHON3="${NMPC_PYTHON3}"
  NMPC_PLOT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/plot_results.py")

# nmpc_ipopt_mhe_reference: header-only Ipopt solver of the moving-horizon-estimation NLP
# (sim/ipopt_mhe_reference.hpp, built on ipopt_driver.hpp), the reference nmpc::MheSolver
# is checked against.
add_library(nmpc_ipopt_mhe_reference INTERFACE)
target_link_libraries(nmpc_ipopt_mhe_reference INTERFACE nmpc_ipopt_reference)

# Monte Carlo campaigns (issue #10, sim/monte_carlo.hpp): the library (its tests
# call it in-process) and tricopter-mc, which runs each variant in a worker
# process of itself and draws the report's PNGs with mc_report.py.
add_library(tricopter_monte_carlo STATIC monte_carlo.cpp)
target_link_libraries(tricopter_monte_carlo PUBLIC tricopter_scenario PRIVATE yaml-cpp)
add_executable(tricopter-mc tricopter_mc.cpp)
target_link_libraries(tricopter-mc PRIVATE tricopter_monte_carlo CLI11::CLI11)
target_compile_definitions(tricopter-mc PRIVATE
  NMPC_PYTHON3="${NMPC_PYTHON3}"
  NMPC_MC_REPORT_SCRIPT="${CMAKE_CURRENT_SOURCE_DIR}/mc_report.py")
