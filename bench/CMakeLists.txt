# nmpc-bench: closed-loop timing and memory of the generated solvers (not a test:
# timings are reported, never asserted).
find_package(Threads REQUIRED)
find_package(CLI11 REQUIRED)
add_executable(nmpc-bench nmpc_bench.cpp)
target_link_libraries(nmpc-bench PRIVATE h_nmpc_solver l_nmpc_solver nmpc_ipopt_reference
  CLI11::CLI11 Threads::Threads)
target_link_libraries(nmpc-bench PRIVATE nmhe_model nmpc_ipopt_mhe_reference)
