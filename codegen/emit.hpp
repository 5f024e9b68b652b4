// Emission stage of the generator: a deterministic C++ printer with common
// subexpression elimination, the model header and source, and an atomic writer.
//
// Determinism: GiNaC orders the operands of sums and products by hashes that
// change between runs, so the printer orders them itself, by a canonical string
// of each operand; temporaries are numbered in that order too.
#pragma once

#include "symbolic.hpp"

#include <string>
#include <utility>
#include <vector>

namespace codegen {

struct Assignment {
  std::string target;  // e.g. "out_f[3]"
  GiNaC::ex value;
};

// Body of one straight-line function: a local per input symbol it uses, the
// shared subexpressions as `const double tmpK`, then the assignments.
std::string print_function_body(const std::vector<Assignment>& assignments,
                                const std::vector<const SymbolVector*>& inputs);

// Bodies of a function split for loop-invariant code motion: `constants`
// computes every maximal subexpression that does not depend on `varying` into
// out_c[0..count), `main` reads them from in_c (the integrator calls the first
// once per shooting interval, where u, p and od are constant).
struct HoistedBodies {
  std::string constants;
  std::string main;
  int count = 0;
};
HoistedBodies print_hoisted_bodies(const std::vector<Assignment>& assignments,
                                   const std::vector<const SymbolVector*>& inputs,
                                   const SymbolVector& varying);

// A finite double as the shortest literal that reads back to the same value
// (std::logic_error for NaN and infinities: the front end rejects them).
std::string format_double(double value);

struct GeneratedFile {
  std::string name;  // file name inside the output folder
  std::string contents;
};

// The model files of one problem: <name>_model.hpp (constants, sparsity, the
// declarations) and <name>_model.cpp (the functions).
std::vector<GeneratedFile> emit_model(const OcpDescription& ocp, const SymbolicProblem& sp);

// The solver files: <name>_solver.h (the C API) and <name>_solver.cpp (the
// engine's RtiSolver, or MheSolver for an estimator, instantiated for the Model
// behind extern "C" forwards).
std::vector<GeneratedFile> emit_solver(const OcpDescription& ocp);

// Writes all files or none: each goes to a temporary in `dir` first and is
// renamed into place only after every file has been written. Files whose
// contents are unchanged are left untouched (keeps build timestamps).
// Throws std::runtime_error.
void write_files_atomically(const std::string& dir, const std::vector<GeneratedFile>& files);

}  // namespace codegen
