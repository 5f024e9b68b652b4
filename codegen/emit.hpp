// Emission stage of the generator: the files of one problem, in memory. The
// model functions are printed by printer.hpp; output_set.hpp writes the files.
#pragma once

#include "output_set.hpp"
#include "symbolic.hpp"

#include <vector>

namespace codegen {

// The model files of one problem: <name>_model.hpp (constants, sparsity, the
// declarations) and <name>_model.cpp (the functions). emit_model.cpp.
std::vector<GeneratedFile> emit_model(const OcpDescription& ocp, const SymbolicProblem& sp);

// The solver files: <name>_solver.h (the C API) and <name>_solver.cpp (the
// engine's RtiSolver, or MheSolver for an estimator, instantiated for the Model
// behind extern "C" forwards); an estimator's names sp.parameter_states.
// emit_c_api.cpp.
std::vector<GeneratedFile> emit_solver(const OcpDescription& ocp, const SymbolicProblem& sp);

}  // namespace codegen
