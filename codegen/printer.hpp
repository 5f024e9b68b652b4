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
// shared subexpressions as `const double tmpK`, then the assignments. With
// Scalar::kFloat every local and temporary is a float and every literal a
// float literal (format_literal), so the std:: functions take their float
// overloads: single-precision arithmetic throughout.
// With `state` and Scalar::kDouble, sin(a) and cos(a) of an argument that
// depends on the state are printed as one `nmpc::sin_cos(a)` (the engine's
// inline pair, nmpc/sin_cos.hpp: the file must include kSinCosHeader where
// the body uses it, uses_sin_cos()).
std::string print_function_body(const std::vector<Assignment>& assignments,
                                const std::vector<const SymbolVector*>& inputs,
                                Scalar scalar = Scalar::kDouble, const SymbolVector* state = nullptr);

inline constexpr const char* kSinCosHeader = "nmpc/sin_cos.hpp";
// Whether a printed body calls nmpc::sin_cos.
bool uses_sin_cos(const std::string& body);

// Bodies of a function split for loop-invariant code motion: `constants`
// computes every maximal subexpression that does not depend on `varying` into
// out_c[0..count), `main` reads them from in_c (the integrator calls the first
// once per shooting interval, where u, p and od are constant). The trigonometry
// left in `main` depends on `varying`: printed as print_function_body's with
// state = varying.
struct HoistedBodies {
  std::string constants;
  std::string main;
  int count = 0;
};
HoistedBodies print_hoisted_bodies(const std::vector<Assignment>& assignments,
                                   const std::vector<const SymbolVector*>& inputs,
                                   const SymbolVector& varying, Scalar scalar = Scalar::kDouble);

// A finite double as the shortest literal that reads back to the same value
// (std::logic_error for NaN and infinities: the front end rejects them).
std::string format_double(double value);

// A number as a literal of the scalar type: format_double's for double; for
// float the shortest literal that reads back to the float nearest value, with
// an `f` suffix ("1.5f", "9.81f"); std::logic_error where that float is not
// finite.
std::string format_literal(double value, Scalar scalar);

// The C++ name of the scalar type: "double" or "float".
const char* scalar_name(Scalar scalar);

}  // namespace codegen
