# A separate project that uses the installed package, as a user would.
cmake_minimum_required(VERSION 3.25)
project(nmpc_install_consumer C CXX)
find_package(tricopter_nmpc REQUIRED)
add_executable(consumer consumer.c)
target_link_libraries(consumer PRIVATE nmpc::h_nmpc_solver m)
set_target_properties(consumer PROPERTIES LINKER_LANGUAGE CXX)
