#include "symbolic.hpp"

#include <cfloat>
#include <cmath>
#include <map>
#include <sstream>

namespace codegen {
namespace {

std::string to_string(const GiNaC::ex& e) {
  std::ostringstream os;
  os << e;
  return os.str();
}

GiNaC::symtab constant_table(const std::vector<Constant>& constants) {
  GiNaC::symtab table;
  for (const Constant& c : constants) table[c.name] = GiNaC::numeric(c.value);
  table["pi"] = GiNaC::Pi;
  return table;
}

// scan_expression has already checked the syntax and the names; GiNaC may still
// refuse (e.g. a function called with the wrong number of arguments).
// Every constant part of an expression must be a finite real double: the
// printer writes doubles and would print only the real part of a complex one
// (sqrt(-1)*x became 0.0) and "nan" or "inf" for the others ((-8)^(1/3),
// 1e400), code that means nothing or does not compile (found with hand-made
// inputs replayed through tests/fuzz/fuzz_ocp; regressions there).
// With scalar: float the printer writes float literals, so a constant must also
// be a normal float: 1e-50 would print as 0.0f and 1e300 as inf.
void check_constants(const Expression& e, const GiNaC::ex& value, Scalar scalar) {
  for (auto it = value.preorder_begin(); it != value.preorder_end(); ++it) {
    if (GiNaC::is_a<GiNaC::symbol>(*it)) continue;
    const GiNaC::ex v = it->evalf();
    if (!GiNaC::is_a<GiNaC::numeric>(v)) continue;  // depends on a variable
    const GiNaC::numeric& n = GiNaC::ex_to<GiNaC::numeric>(v);
    if (!n.is_real() || !std::isfinite(n.to_double())) {
      throw InputError(e.where.str() + ": expression '" + e.text + "' has the constant " + to_string(*it) +
                       ", which is not a finite real number");
    }
    const double d = std::fabs(n.to_double());
    if (scalar == Scalar::kFloat && d != 0.0 && (d < FLT_MIN || d > FLT_MAX)) {
      throw InputError(e.where.str() + ": expression '" + e.text + "' has the constant " + to_string(*it) +
                       ", outside the range of a normal float (scalar: float)");
    }
  }
}

GiNaC::ex parse(const Expression& e, const GiNaC::symtab& table, Scalar scalar = Scalar::kDouble) {
  GiNaC::ex value;
  try {
    GiNaC::parser reader(table, /*strict=*/true);
    value = reader(e.text);
  } catch (const std::exception& error) {
    throw InputError(e.where.str() + ": cannot use expression '" + e.text + "': " + error.what());
  }
  check_constants(e, value, scalar);
  return value;
}

SymbolVector make_symbols(const std::string& argument, const std::vector<Variable>& vars,
                          bool scaled_names) {
  SymbolVector v;
  v.argument = argument;
  for (const Variable& var : vars) {
    const bool scaled = scaled_names && var.scale != 1.0;
    const std::string local = scaled ? var.name + "_scaled" : var.name;
    v.symbols.emplace_back(local);
    v.local_names.push_back(local);
  }
  return v;
}

}  // namespace

double evaluate_constant(const Expression& e, const std::vector<Constant>& constants) {
  const GiNaC::ex value = parse(e, constant_table(constants)).evalf();
  if (!GiNaC::is_a<GiNaC::numeric>(value) || !GiNaC::ex_to<GiNaC::numeric>(value).is_real()) {
    throw InputError(e.where.str() + ": '" + e.text + "' is not a real constant");
  }
  const double d = GiNaC::ex_to<GiNaC::numeric>(value).to_double();
  if (!std::isfinite(d)) throw InputError(e.where.str() + ": '" + e.text + "' is not finite");
  return d;
}

SparseExpressionMatrix jacobian(const std::vector<GiNaC::ex>& f,
                                const std::vector<GiNaC::realsymbol>& vars) {
  SparseExpressionMatrix m;
  m.rows = static_cast<int>(f.size());
  m.cols = static_cast<int>(vars.size());
  for (int c = 0; c < m.cols; ++c) {
    for (int r = 0; r < m.rows; ++r) {
      const GiNaC::ex d = f[r].diff(vars[c]);
      if (d.is_zero()) continue;
      m.nonzeros.emplace_back(r, c);
      m.values.push_back(d);
    }
  }
  return m;
}

SymbolicProblem build_symbolic(const OcpDescription& ocp) {
  SymbolicProblem sp;
  sp.x = make_symbols("in_x", ocp.states, /*scaled_names=*/true);
  sp.u = make_symbols("in_u", ocp.controls, false);
  sp.p = make_symbols("in_p", ocp.parameters, false);
  sp.od = make_symbols("in_od", ocp.online_data, false);

  GiNaC::symtab table = constant_table(ocp.constants);
  for (size_t i = 0; i < ocp.states.size(); ++i) {
    table[ocp.states[i].name] = GiNaC::numeric(ocp.states[i].scale) * sp.x.symbols[i];
  }
  auto add = [&table](const std::vector<Variable>& vars, const SymbolVector& syms) {
    for (size_t i = 0; i < vars.size(); ++i) table[vars[i].name] = syms.symbols[i];
  };
  add(ocp.controls, sp.u);
  add(ocp.parameters, sp.p);
  add(ocp.online_data, sp.od);
  for (const NamedExpression& d : ocp.definitions) table[d.name] = parse(d.expr, table, ocp.scalar);

  for (size_t i = 0; i < ocp.states.size(); ++i) {
    sp.f.push_back(parse(ocp.dynamics[i], table, ocp.scalar) / GiNaC::numeric(ocp.states[i].scale));
  }
  for (const Expression& e : ocp.stage_cost.outputs) sp.y.push_back(parse(e, table, ocp.scalar));
  for (const Expression& e : ocp.terminal_cost.outputs) sp.y_terminal.push_back(parse(e, table, ocp.scalar));

  sp.f_x = jacobian(sp.f, sp.x.symbols);
  sp.f_u = jacobian(sp.f, sp.u.symbols);
  sp.f_p = jacobian(sp.f, sp.p.symbols);
  sp.y_x = jacobian(sp.y, sp.x.symbols);
  sp.y_u = jacobian(sp.y, sp.u.symbols);
  sp.y_terminal_x = jacobian(sp.y_terminal, sp.x.symbols);
  while (sp.parameter_states < static_cast<int>(sp.f.size()) &&
         sp.f[sp.f.size() - 1 - sp.parameter_states].is_zero())
    ++sp.parameter_states;
  return sp;
}

}  // namespace codegen
