# Package file of the installed solvers: find_package(tricopter_nmpc) gives the
# targets nmpc::nmpc_engine, nmpc::<problem>_model and nmpc::<problem>_solver.
include(CMakeFindDependencyMacro)
find_dependency(Eigen3 3.4 NO_MODULE)
include("${CMAKE_CURRENT_LIST_DIR}/tricopter_nmpcTargets.cmake")
