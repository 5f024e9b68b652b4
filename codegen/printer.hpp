// The canonical C++ printer of the generator: straight-line function bodies
// with common subexpression elimination, from GiNaC expressions.
//
// Determinism: GiNaC orders the operands of sums and products by hashes that
// change between runs, so the printer orders them itself, by a canonical string
// of each operand; temporaries are numbered in that order too.
#pragma once

#include "symbolic.hpp"

#include <string>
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

}  // namespace codegen
