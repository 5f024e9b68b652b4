// Symbolic stage of the generator: GiNaC expressions of an OcpDescription,
// their Jacobians and sparsity patterns.
//
// Variables with a scale s are replaced by s * v_scaled, so every function the
// generator emits works in solver units: the dynamics of a scaled state are
// d(v / s)/dt and every Jacobian is taken with respect to the scaled variable.
// Outputs (cost terms) stay in the units they were written in.
#pragma once

#include "ocp_file.hpp"

#include <ginac/ginac.h>

#include <string>
#include <utility>
#include <vector>

namespace codegen {

// Evaluates a constant expression over the given constants and pi.
// Throws InputError at `e.where` if it uses any other name or is not finite.
double evaluate_constant(const Expression& e, const std::vector<Constant>& constants);

// A rows x cols matrix of expressions, stored by its structural non-zeros in
// column-major order (the order the generated code writes them).
struct SparseExpressionMatrix {
  int rows = 0;
  int cols = 0;
  std::vector<std::pair<int, int>> nonzeros;  // (row, col)
  std::vector<GiNaC::ex> values;              // same order as nonzeros
};

// One input vector of the generated functions: its symbols and the local names
// the printer gives them.
struct SymbolVector {
  std::string argument;                // C argument name, e.g. "in_x"
  std::vector<GiNaC::realsymbol> symbols;
  std::vector<std::string> local_names;  // C identifiers
};

struct SymbolicProblem {
  SymbolVector x, u, p, od;
  std::vector<GiNaC::ex> f;  // dynamics in solver units, one per state
  SparseExpressionMatrix f_x, f_u, f_p;
  std::vector<GiNaC::ex> y, y_terminal;  // least-squares outputs
  SparseExpressionMatrix y_x, y_u, y_terminal_x;
  // An estimator's estimated parameters: the trailing states whose dynamics are
  // identically zero (their count).
  int parameter_states = 0;
};

// Builds the expressions. Throws InputError (with the location of the
// offending expression) where GiNaC refuses one.
SymbolicProblem build_symbolic(const OcpDescription& ocp);

// Jacobian of `f` with respect to `vars`, structural zeros dropped.
SparseExpressionMatrix jacobian(const std::vector<GiNaC::ex>& f,
                                const std::vector<GiNaC::realsymbol>& vars);

}  // namespace codegen
