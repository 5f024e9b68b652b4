#include "emit.hpp"

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <unistd.h>

namespace codegen {
namespace {

using GiNaC::ex;

double to_double(const ex& e) { return GiNaC::ex_to<GiNaC::numeric>(e.evalf()).to_double(); }

// A printed C expression and whether it must be parenthesised as an operand of
// a product or a power.
struct Printed {
  std::string text;
  bool needs_parens;  // a sum or a leading minus
};

std::string as_operand(const Printed& p) { return p.needs_parens ? "(" + p.text + ")" : p.text; }

constexpr int kNone = -1;  // "no node": the value is a plain number

// A canonical expression DAG built from GiNaC's: operands sorted by a canonical
// key, and every sum scaled so that its first term is positive (the sign moves
// to the enclosing product). GiNaC itself may hold -(a - b)*v in one run and
// (b - a)*v in the next; both become the same node here.
struct Node {
  enum class Kind { kSymbol, kNumber, kSum, kProduct, kPower, kFunction } kind;
  std::string name;                          // symbol or function name
  double value = 0;                          // number; sum's constant; product's coefficient
  std::vector<std::pair<double, int>> terms;  // sum: (coefficient, node)
  std::vector<int> args;                     // product factors, power (base, exponent), function args
  std::string key;
};

class Dag {
 public:
  // value = first * node(second)
  std::pair<double, int> convert(const ex& e) {
    if (GiNaC::is_a<GiNaC::numeric>(e) || GiNaC::is_a<GiNaC::constant>(e)) return {to_double(e), kNone};
    if (GiNaC::is_a<GiNaC::symbol>(e)) {
      Node n{Node::Kind::kSymbol, {}, 0, {}, {}, {}};
      n.name = GiNaC::ex_to<GiNaC::symbol>(e).get_name();
      n.key = n.name;
      return {1.0, intern(std::move(n))};
    }
    if (GiNaC::is_a<GiNaC::add>(e)) return convert_sum(e);
    if (GiNaC::is_a<GiNaC::mul>(e)) return convert_product(e);
    if (GiNaC::is_a<GiNaC::power>(e)) return convert_power(e);
    if (GiNaC::is_a<GiNaC::function>(e)) {
      Node n{Node::Kind::kFunction, {}, 0, {}, {}, {}};
      n.name = GiNaC::ex_to<GiNaC::function>(e).get_name();
      n.key = n.name + "(";
      for (size_t i = 0; i < e.nops(); ++i) {
        n.args.push_back(as_node(convert(e.op(i).expand())));
        n.key += (i ? "," : "") + nodes_[n.args.back()].key;
      }
      n.key += ")";
      return {1.0, intern(std::move(n))};
    }
    std::ostringstream os;
    os << e;
    throw std::runtime_error("cannot print expression " + os.str());
  }

  // A node for c * node.
  int as_node(std::pair<double, int> v) {
    if (v.second == kNone) {
      Node n{Node::Kind::kNumber, {}, 0, {}, {}, {}};
      n.value = v.first;
      n.key = format_double(v.first);
      return intern(std::move(n));
    }
    if (v.first == 1.0) return v.second;
    Node n{Node::Kind::kProduct, {}, 0, {}, {}, {}};
    n.value = v.first;
    n.args = {v.second};
    n.key = "*" + format_double(v.first) + "(" + nodes_[v.second].key + ")";
    return intern(std::move(n));
  }

  const Node& operator[](int i) const { return nodes_[i]; }

 private:
  std::pair<double, int> convert_sum(const ex& e) {
    double constant = 0;
    std::map<int, double> by_node;
    for (size_t i = 0; i < e.nops(); ++i) {
      const auto [c, n] = convert(e.op(i));
      if (n == kNone) constant += c;
      else by_node[n] += c;
    }
    Node s{Node::Kind::kSum, {}, 0, {}, {}, {}};
    for (const auto& [n, c] : by_node) {
      if (c != 0.0) s.terms.emplace_back(c, n);
    }
    if (s.terms.empty()) return {constant, kNone};
    if (s.terms.size() == 1 && constant == 0.0) return s.terms[0];
    std::sort(s.terms.begin(), s.terms.end(),
              [this](const auto& a, const auto& b) { return nodes_[a.second].key < nodes_[b.second].key; });
    const double sign = s.terms[0].first < 0 ? -1.0 : 1.0;
    s.key = "+(";
    for (auto& [c, n] : s.terms) {
      c *= sign;
      s.key += format_double(c) + "*" + nodes_[n].key + ",";
    }
    s.value = sign * constant;
    s.key += format_double(s.value) + ")";
    return {sign, intern(std::move(s))};
  }

  std::pair<double, int> convert_product(const ex& e) {
    double coeff = 1;
    std::vector<int> factors;
    for (size_t i = 0; i < e.nops(); ++i) {
      const auto [c, n] = convert(e.op(i));
      coeff *= c;
      if (n == kNone) continue;
      const Node& f = nodes_[n];
      if (f.kind == Node::Kind::kProduct) {  // flatten (a scaled factor from as_node)
        coeff *= f.value;
        factors.insert(factors.end(), f.args.begin(), f.args.end());
      } else {
        factors.push_back(n);
      }
    }
    if (factors.empty()) return {coeff, kNone};
    if (factors.size() == 1) return {coeff, factors[0]};
    std::sort(factors.begin(), factors.end(), [this](int a, int b) { return nodes_[a].key < nodes_[b].key; });
    Node p{Node::Kind::kProduct, {}, 0, {}, {}, {}};
    p.value = 1.0;
    p.args = factors;
    p.key = "*(";
    for (int f : factors) p.key += nodes_[f].key + ",";
    p.key += ")";
    return {coeff, intern(std::move(p))};
  }

  std::pair<double, int> convert_power(const ex& e) {
    auto [cb, nb] = convert(e.op(0));
    const bool numeric_exponent = GiNaC::is_a<GiNaC::numeric>(e.op(1));
    const double n = numeric_exponent ? to_double(e.op(1)) : 0.0;
    if (numeric_exponent && nb == kNone) return {std::pow(cb, n), kNone};
    double outer = 1.0;
    if (numeric_exponent && (cb > 0 || n == std::floor(n))) {
      outer = std::pow(cb, n);  // (c b)^n = c^n b^n
    } else {
      nb = as_node({cb, nb});
    }
    Node p{Node::Kind::kPower, {}, 0, {}, {}, {}};
    p.args = {nb, as_node(convert(e.op(1)))};
    p.key = "^(" + nodes_[p.args[0]].key + "," + nodes_[p.args[1]].key + ")";
    return {outer, intern(std::move(p))};
  }

  int intern(Node&& n) {
    auto it = ids_.find(n.key);
    if (it != ids_.end()) return it->second;
    const int id = static_cast<int>(nodes_.size());
    ids_.emplace(n.key, id);
    nodes_.push_back(std::move(n));
    return id;
  }

  std::vector<Node> nodes_;
  std::map<std::string, int> ids_;
};

// Prints nodes of a Dag, sharing every node used more than once as a temporary.
class CsePrinter {
 public:
  // `external`: nodes computed elsewhere, printed as the given name.
  explicit CsePrinter(const Dag& dag, std::map<int, std::string> external = {})
      : dag_(dag), temp_of_(std::move(external)) {}

  void count(int id) {
    if (id == kNone) return;
    const Node& n = dag_[id];
    if (n.kind == Node::Kind::kSymbol || n.kind == Node::Kind::kNumber) return;
    if (temp_of_.count(id) && !uses_.count(id)) return;  // external
    if (++uses_[id] > 1) return;
    for (const auto& t : n.terms) count(t.second);
    for (int a : n.args) count(a);
    // b^2, b^3 and b^1.5 print their base more than once, and a negative power
    // is printed as a division by its base elsewhere: make the base a temporary.
    if (n.kind == Node::Kind::kPower && dag_[n.args[1]].kind == Node::Kind::kNumber) {
      const double e = dag_[n.args[1]].value;
      if (e < 0 || e == 2.0 || e == 3.0 || e == 1.5) count(n.args[0]);
    }
  }

  // c * node
  Printed print_scaled(double c, int id) {
    if (id == kNone) return {format_double(c), c < 0};
    const Printed p = print(id);
    if (c == 1.0) return p;
    if (c == -1.0) return {"-" + as_operand(p), true};
    return {format_double(c) + "*" + as_operand(p), c < 0};
  }

  Printed print(int id) {
    const Node& n = dag_[id];
    if (n.kind == Node::Kind::kSymbol) {
      used_symbols_.insert(n.name);
      return {n.name, false};
    }
    if (n.kind == Node::Kind::kNumber) return {format_double(n.value), n.value < 0};
    auto t = temp_of_.find(id);
    if (t != temp_of_.end()) return {t->second, false};
    Printed p = print_node(n);
    if (uses_[id] > 1) {
      const std::string name = "tmp" + std::to_string(temps_count_++);
      temps_ += "  const double " + name + " = " + p.text + ";\n";
      temp_of_.emplace(id, name);
      return {name, false};
    }
    return p;
  }

  const std::string& temps() const { return temps_; }
  const std::set<std::string>& used_symbols() const { return used_symbols_; }

 private:
  Printed print_node(const Node& n) {
    switch (n.kind) {
      case Node::Kind::kSum: {
        std::string s;
        for (const auto& [c, t] : n.terms) append_term(s, print_scaled(c, t).text);
        if (n.value != 0.0) append_term(s, format_double(n.value));
        return {s, true};
      }
      case Node::Kind::kProduct: return print_product(n);
      case Node::Kind::kPower: return print_power(n.args[0], n.args[1], false);
      case Node::Kind::kFunction: {
        static const std::map<std::string, std::string> names = {
            {"sin", "std::sin"},     {"cos", "std::cos"},   {"tan", "std::tan"},   {"asin", "std::asin"},
            {"acos", "std::acos"},   {"atan", "std::atan"}, {"atan2", "std::atan2"}, {"exp", "std::exp"},
            {"log", "std::log"},     {"abs", "std::fabs"},  {"sinh", "std::sinh"}, {"cosh", "std::cosh"},
            {"tanh", "std::tanh"}};
        auto it = names.find(n.name);
        if (it == names.end()) throw std::runtime_error("no C++ function for " + n.name);
        std::string s = it->second + "(";
        for (size_t i = 0; i < n.args.size(); ++i) s += (i ? ", " : "") + print(n.args[i]).text;
        return {s + ")", false};
      }
      default: throw std::runtime_error("unexpected node");
    }
  }

  static void append_term(std::string& s, const std::string& t) {
    if (s.empty()) s = t;
    else if (t[0] == '-') s += " - " + t.substr(1);
    else s += " + " + t;
  }

  Printed print_product(const Node& n) {
    std::string num, den;
    for (int f : n.args) {
      const Node& fn = dag_[f];
      const bool inverse = fn.kind == Node::Kind::kPower && dag_[fn.args[1]].kind == Node::Kind::kNumber &&
                           dag_[fn.args[1]].value < 0 && uses_[f] <= 1;
      std::string& side = inverse ? den : num;
      const std::string text = inverse ? as_operand(print_power(fn.args[0], fn.args[1], true))
                                       : as_operand(print(f));
      side += (side.empty() ? "" : "*") + text;
    }
    const double c = n.value;
    std::string s;
    if (std::fabs(c) != 1.0 || num.empty()) s = format_double(std::fabs(c));
    if (!num.empty()) s += (s.empty() ? "" : "*") + num;
    if (!den.empty()) s += "/" + (den.find_first_of("*/") != std::string::npos ? "(" + den + ")" : den);
    if (c < 0) return {"-" + s, true};
    return {s, false};
  }

  // base^exponent, or base^-exponent where `negate` (the denominator of a product).
  Printed print_power(int base, int exponent, bool negate) {
    const std::string b = as_operand(print(base));
    const Node& e = dag_[exponent];
    if (e.kind == Node::Kind::kNumber) {
      const double n = negate ? -e.value : e.value;
      if (n == 1.0) return {b, false};
      if (n == 2.0) return {b + "*" + b, false};
      if (n == 3.0) return {b + "*" + b + "*" + b, false};
      if (n == 0.5) return {"std::sqrt(" + b + ")", false};
      if (n == 1.5) return {b + "*std::sqrt(" + b + ")", false};
      if (n == -1.0 || n == -2.0 || n == -3.0 || n == -0.5 || n == -1.5) {
        const std::string pos = print_power(base, exponent, !negate).text;
        return {"1.0/" + (pos.find('*') != std::string::npos ? "(" + pos + ")" : pos), false};
      }
      return {"std::pow(" + b + ", " + format_double(n) + ")", false};
    }
    const std::string x = print(exponent).text;
    return {"std::pow(" + b + ", " + (negate ? "-(" + x + ")" : x) + ")", false};
  }

  const Dag& dag_;
  std::map<int, int> uses_;
  std::map<int, std::string> temp_of_;
  std::string temps_;
  int temps_count_ = 0;
  std::set<std::string> used_symbols_;
};

// Whether each node depends on any of `symbols` (memoised over the DAG).
class Dependence {
 public:
  Dependence(const Dag& dag, const std::set<std::string>& symbols) : dag_(dag), symbols_(symbols) {}
  bool operator()(int id) {
    if (id == kNone) return false;
    auto it = memo_.find(id);
    if (it != memo_.end()) return it->second;
    const Node& n = dag_[id];
    bool d = n.kind == Node::Kind::kSymbol && symbols_.count(n.name);
    for (const auto& t : n.terms) d = d || (*this)(t.second);
    for (int a : n.args) d = d || (*this)(a);
    return memo_[id] = d;
  }

 private:
  const Dag& dag_;
  const std::set<std::string>& symbols_;
  std::map<int, bool> memo_;
};

std::string cpp_string(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') out += '\\';
    out += c;
  }
  return out + "\"";
}

template <typename T, typename F>
std::string join(const std::vector<T>& v, F&& format) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + format(v[i]);
  return s;
}

std::string number_or_infinity(double d) {
  if (std::isinf(d)) return d > 0 ? "kInf" : "-kInf";
  return format_double(d);
}

std::string double_array(const std::string& name, const std::string& size,
                         const std::vector<double>& values) {
  return "  static constexpr std::array<double, " + size + "> " + name + " = {{" +
         join(values, number_or_infinity) + "}};\n";
}

std::string string_array(const std::string& name, const std::string& size,
                         const std::vector<std::string>& values) {
  return "  static constexpr std::array<const char*, " + size + "> " + name + " = {{" +
         join(values, cpp_string) + "}};\n";
}

std::string sparsity(const std::string& prefix, const SparseExpressionMatrix& m) {
  std::vector<int> rows, cols;
  for (const auto& [r, c] : m.nonzeros) {
    rows.push_back(r);
    cols.push_back(c);
  }
  const auto to_s = [](int i) { return std::to_string(i); };
  const std::string nnz = "k" + prefix + "Nnz";
  return "  static constexpr int " + nnz + " = " + std::to_string(m.nonzeros.size()) + ";\n" +
         "  static constexpr std::array<std::uint16_t, " + nnz + "> k" + prefix + "Rows = {{" +
         join(rows, to_s) + "}};\n" + "  static constexpr std::array<std::uint16_t, " + nnz +
         "> k" + prefix + "Cols = {{" + join(cols, to_s) + "}};\n";
}

void add_matrix(std::vector<Assignment>& out, const std::string& target,
                const SparseExpressionMatrix& m) {
  for (size_t i = 0; i < m.values.size(); ++i) {
    const auto [r, c] = m.nonzeros[i];
    out.push_back({target + "[" + std::to_string(c * m.rows + r) + "]", m.values[i]});
  }
}

void add_vector(std::vector<Assignment>& out, const std::string& target,
                const std::vector<ex>& v) {
  for (size_t i = 0; i < v.size(); ++i) {
    out.push_back({target + "[" + std::to_string(i) + "]", v[i]});
  }
}

std::vector<std::string> field(const std::vector<Variable>& vars, std::string Variable::*member) {
  std::vector<std::string> out;
  for (const Variable& v : vars) out.push_back(v.*member);
  return out;
}

std::vector<double> field(const std::vector<Variable>& vars, double Variable::*member) {
  std::vector<double> out;
  for (const Variable& v : vars) out.push_back(v.*member);
  return out;
}

std::vector<double> divided(const std::vector<Variable>& vars, double Variable::*member) {
  std::vector<double> out;
  for (const Variable& v : vars) out.push_back(v.*member / v.scale);
  return out;
}

std::string variable_block(const std::string& what, const std::string& size,
                           const std::vector<Variable>& vars) {
  return string_array("k" + what + "Names", size, field(vars, &Variable::name)) +
         string_array("k" + what + "Units", size, field(vars, &Variable::unit));
}

std::string function(const std::string& signature, const std::vector<Assignment>& body,
                     const std::vector<const SymbolVector*>& inputs) {
  return "void Model::" + signature + " {\n" + print_function_body(body, inputs) + "}\n\n";
}

std::string params(const std::vector<std::string>& names) {
  std::string s;
  for (size_t i = 0; i < names.size(); ++i) {
    const bool out = names[i].rfind("out_", 0) == 0;
    s += std::string(i ? ", " : "") + "[[maybe_unused]] " + (out ? "double* " : "const double* ") +
         names[i];
  }
  return s;
}

}  // namespace

std::string format_double(double value) {
  // "nan" or "inf" in generated code does not compile, or computes nonsense;
  // the front end refuses such constants (symbolic.cpp), so this is a bug.
  if (!std::isfinite(value)) throw std::logic_error("format_double: " + std::to_string(value) + " is not finite");
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof buf, value);  // shortest round trip
  std::string s(buf, result.ptr);
  if (s.find_first_of(".en") == std::string::npos) s += ".0";
  return s;
}

namespace {

std::string locals_for(const std::set<std::string>& used, const std::vector<const SymbolVector*>& inputs) {
  std::string locals;
  for (const SymbolVector* in : inputs) {
    for (size_t i = 0; i < in->symbols.size(); ++i) {
      if (used.count(in->local_names[i])) {
        locals += "  const double " + in->local_names[i] + " = " + in->argument + "[" + std::to_string(i) + "];\n";
      }
    }
  }
  return locals;
}

// Converts the assignments into one Dag. Expanded sums of products are
// canonical up to the order of their operands, which Dag sorts; GiNaC's
// unexpanded forms depend on its run-dependent order.
std::vector<std::pair<double, int>> convert_all(Dag& dag, const std::vector<Assignment>& assignments) {
  std::vector<std::pair<double, int>> values;
  for (const Assignment& a : assignments) values.push_back(dag.convert(a.value.expand()));
  return values;
}

std::string print_assignments(const Dag& dag, const std::vector<Assignment>& assignments,
                              const std::vector<std::pair<double, int>>& values,
                              const std::vector<const SymbolVector*>& inputs,
                              std::map<int, std::string> external = {}) {
  CsePrinter printer(dag, std::move(external));
  for (const auto& v : values) printer.count(v.second);
  std::string lines;
  for (size_t i = 0; i < assignments.size(); ++i) {
    lines += "  " + assignments[i].target + " = " + printer.print_scaled(values[i].first, values[i].second).text + ";\n";
  }
  return locals_for(printer.used_symbols(), inputs) + printer.temps() + lines;
}

}  // namespace

std::string print_function_body(const std::vector<Assignment>& assignments,
                                const std::vector<const SymbolVector*>& inputs) {
  Dag dag;
  const auto values = convert_all(dag, assignments);
  return print_assignments(dag, assignments, values, inputs);
}

HoistedBodies print_hoisted_bodies(const std::vector<Assignment>& assignments,
                                   const std::vector<const SymbolVector*>& inputs,
                                   const SymbolVector& varying) {
  Dag dag;
  const auto values = convert_all(dag, assignments);
  std::set<std::string> varying_names(varying.local_names.begin(), varying.local_names.end());
  Dependence depends(dag, varying_names);
  // The largest non-trivial subexpressions free of the varying inputs, in the
  // (canonical) order the printer meets them.
  std::vector<int> hoisted;
  std::set<int> seen;
  std::function<void(int)> visit = [&](int id) {
    if (id == kNone || !seen.insert(id).second) return;
    const Node& n = dag[id];
    if (n.kind == Node::Kind::kSymbol || n.kind == Node::Kind::kNumber) return;
    if (!depends(id)) {
      hoisted.push_back(id);
      return;
    }
    for (const auto& t : n.terms) visit(t.second);
    for (int a : n.args) visit(a);
  };
  for (const auto& v : values) visit(v.second);

  HoistedBodies out;
  out.count = static_cast<int>(hoisted.size());
  std::map<int, std::string> external;
  std::vector<Assignment> constant_assignments;
  std::vector<std::pair<double, int>> constant_values;
  for (size_t i = 0; i < hoisted.size(); ++i) {
    external.emplace(hoisted[i], "in_c[" + std::to_string(i) + "]");
    constant_assignments.push_back({"out_c[" + std::to_string(i) + "]", GiNaC::ex()});
    constant_values.emplace_back(1.0, hoisted[i]);
  }
  std::vector<const SymbolVector*> constant_inputs;
  for (const SymbolVector* in : inputs) {
    if (in != &varying) constant_inputs.push_back(in);
  }
  out.constants = print_assignments(dag, constant_assignments, constant_values, constant_inputs);
  out.main = print_assignments(dag, assignments, values, inputs, external);
  return out;
}

std::vector<GeneratedFile> emit_model(const OcpDescription& ocp, const SymbolicProblem& sp) {
  const std::string ns = "nmpc_generated::" + ocp.name;
  const bool estimator = ocp.kind == ProblemKind::kEstimator;
  const std::string banner = "// Generated by nmpc-codegen from " +
                             std::filesystem::path(ocp.source_file).filename().string() +
                             " (model " + ocp.model_name + "). Do not edit: regenerate.\n";

  const std::vector<const SymbolVector*> all = {&sp.x, &sp.u, &sp.p, &sp.od};
  const std::vector<const SymbolVector*> terminal = {&sp.x, &sp.p, &sp.od};
  std::vector<Assignment> f, fj, y, yN;
  add_vector(f, "out_f", sp.f);
  add_vector(fj, "out_f", sp.f);
  add_matrix(fj, "out_f_x", sp.f_x);
  add_matrix(fj, "out_f_u", sp.f_u);
  add_matrix(fj, "out_f_p", sp.f_p);
  add_vector(y, "out_y", sp.y);
  add_matrix(y, "out_y_x", sp.y_x);
  add_matrix(y, "out_y_u", sp.y_u);
  add_vector(yN, "out_y", sp.y_terminal);
  add_matrix(yN, "out_y_x", sp.y_terminal_x);
  const HoistedBodies hoisted = print_hoisted_bodies(fj, all, sp.x);

  std::ostringstream h;
  h << banner
    << "// " << ocp.description << "\n"
    << "//\n"
    << "// Model functions write only the structural non-zeros of their Jacobians\n"
    << "// (the k*Rows/k*Cols patterns below, column-major); callers keep the other\n"
    << "// entries at zero. All states are in solver units (value / kStateScale).\n"
    << "#pragma once\n\n#include <array>\n#include <cstdint>\n#include <limits>\n\n"
    << "namespace " << ns << " {\n\n"
    << "struct Model {\n"
    << "  static constexpr double kInf = std::numeric_limits<double>::infinity();\n"
    << "  static constexpr const char* kName = " << cpp_string(ocp.name) << ";\n"
    << "  static constexpr bool kIsEstimator = " << (estimator ? "true" : "false") << ";\n"
    << "  static constexpr int kNx = " << ocp.states.size() << ";   // states\n"
    << "  static constexpr int kNu = " << ocp.controls.size() << ";   // controls\n"
    << "  static constexpr int kNp = " << ocp.parameters.size()
    << ";   // parameters, constant over the horizon\n"
    << "  static constexpr int kNod = " << ocp.online_data.size() << ";  // online data, per stage\n"
    << "  static constexpr int kNy = " << sp.y.size() << ";  // stage least-squares outputs\n"
    << "  static constexpr int kNyN = " << sp.y_terminal.size()
    << ";  // terminal least-squares outputs\n"
    << "  static constexpr int kN = " << ocp.horizon_N << ";  // shooting intervals\n"
    << "  static constexpr double kIntervalS = " << format_double(ocp.interval_s) << ";\n"
    << "  static constexpr int kIntegratorSteps = " << ocp.integrator_steps << ";  // "
    << ocp.integrator << " steps per interval\n\n";
  h << variable_block("State", "kNx", ocp.states) << variable_block("Control", "kNu", ocp.controls)
    << variable_block("Parameter", "kNp", ocp.parameters)
    << variable_block("OnlineData", "kNod", ocp.online_data) << "\n"
    << double_array("kStateScale", "kNx", field(ocp.states, &Variable::scale))
    << "  // Bounds in solver units (+-kInf: none).\n"
    << double_array("kStateMin", "kNx", divided(ocp.states, &Variable::min))
    << double_array("kStateMax", "kNx", divided(ocp.states, &Variable::max))
    << double_array("kControlMin", "kNu", field(ocp.controls, &Variable::min))
    << double_array("kControlMax", "kNu", field(ocp.controls, &Variable::max))
    << double_array("kParameterDefault", "kNp", field(ocp.parameters, &Variable::default_value))
    << double_array("kOnlineDataDefault", "kNod", field(ocp.online_data, &Variable::default_value))
    << "\n  // Least-squares cost 1/2 sum |y - y_ref|^2_W + 1/2 |yN - yN_ref|^2_WN, W diagonal.\n"
    << double_array("kStageWeight", "kNy", ocp.stage_cost.weights)
    << double_array("kStageReference", "kNy", ocp.stage_cost.reference)
    << double_array("kTerminalWeight", "kNyN", ocp.terminal_cost.weights)
    << double_array("kTerminalReference", "kNyN", ocp.terminal_cost.reference);
  if (estimator) {
    std::vector<double> prior = ocp.estimator->arrival_prior;
    for (size_t i = 0; i < prior.size(); ++i) prior[i] /= ocp.states[i].scale;
    h << "\n  // Estimator: arrival cost and additive process noise, in solver units.\n"
      << double_array("kArrivalWeight", "kNx", ocp.estimator->arrival_weights)
      << double_array("kArrivalPrior", "kNx", prior)
      << double_array("kProcessNoiseWeight", "kNx", ocp.estimator->process_noise_weights)
      << "  // Arrival cost update: false = fixed weights and the previous window's second\n"
      << "  // node as the prior; true = the filter update (MheArrival::kFilter).\n"
      << "  static constexpr bool kArrivalFilter = " << (ocp.estimator->arrival_filter ? "true" : "false") << ";\n";
  }
  h << "\n  // Sparsity of the Jacobians (row, column), in the order they are written.\n"
    << sparsity("Fx", sp.f_x) << sparsity("Fu", sp.f_u) << sparsity("Fp", sp.f_p)
    << sparsity("Yx", sp.y_x) << sparsity("Yu", sp.y_u) << sparsity("YNx", sp.y_terminal_x)
    << "\n"
    << "  // xdot = f(x, u, p, od)\n"
    << "  static void dynamics(const double* in_x, const double* in_u, const double* in_p,\n"
    << "                       const double* in_od, double* out_f);\n"
    << "  // f and its Jacobians d f/d x (kNx x kNx), d f/d u (kNx x kNu), d f/d p (kNx x kNp)\n"
    << "  static void dynamics_jacobian(const double* in_x, const double* in_u, const double* in_p,\n"
    << "                                const double* in_od, double* out_f, double* out_f_x,\n"
    << "                                double* out_f_u, double* out_f_p);\n"
    << "  // The same split for integrators: interval_constants() computes the parts that\n"
    << "  // depend on u, p and od only (constant over a shooting interval) into\n"
    << "  // c[kNumIntervalConstants]; dynamics_jacobian() with c reuses them at every stage.\n"
    << "  static constexpr int kNumIntervalConstants = " << hoisted.count << ";\n"
    << "  static void interval_constants(const double* in_u, const double* in_p, const double* in_od,\n"
    << "                                 double* out_c);\n"
    << "  static void dynamics_jacobian(const double* in_x, const double* in_u, const double* in_p,\n"
    << "                                const double* in_od, const double* in_c, double* out_f,\n"
    << "                                double* out_f_x, double* out_f_u, double* out_f_p);\n"
    << "  // y (kNy) and d y/d x (kNy x kNx), d y/d u (kNy x kNu)\n"
    << "  static void stage_output(const double* in_x, const double* in_u, const double* in_p,\n"
    << "                           const double* in_od, double* out_y, double* out_y_x,\n"
    << "                           double* out_y_u);\n"
    << "  // yN (kNyN) and d yN/d x (kNyN x kNx)\n"
    << "  static void terminal_output(const double* in_x, const double* in_p, const double* in_od,\n"
    << "                              double* out_y, double* out_y_x);\n"
    << "};\n\n}  // namespace " << ns << "\n";

  std::ostringstream c;
  c << banner << "#include \"" << ocp.name << "_model.hpp\"\n\n#include <cmath>\n\n"
    << "namespace " << ns << " {\n\n"
    << function("dynamics(" + params({"in_x", "in_u", "in_p", "in_od", "out_f"}) + ")", f, all)
    << "void Model::dynamics_jacobian(" +
           params({"in_x", "in_u", "in_p", "in_od", "out_f", "out_f_x", "out_f_u", "out_f_p"}) + ") {\n"
    << "  double c[kNumIntervalConstants > 0 ? kNumIntervalConstants : 1];\n"
    << "  interval_constants(in_u, in_p, in_od, c);\n"
    << "  dynamics_jacobian(in_x, in_u, in_p, in_od, c, out_f, out_f_x, out_f_u, out_f_p);\n}\n\n"
    << "void Model::interval_constants(" + params({"in_u", "in_p", "in_od", "out_c"}) + ") {\n"
    << hoisted.constants << "}\n\n"
    << "void Model::dynamics_jacobian(" +
           params({"in_x", "in_u", "in_p", "in_od", "in_c", "out_f", "out_f_x", "out_f_u", "out_f_p"}) + ") {\n"
    << hoisted.main << "}\n\n"
    << function("stage_output(" + params({"in_x", "in_u", "in_p", "in_od", "out_y", "out_y_x",
                                          "out_y_u"}) + ")", y, all)
    << function("terminal_output(" + params({"in_x", "in_p", "in_od", "out_y", "out_y_x"}) + ")",
                yN, terminal)
    << "}  // namespace " << ns << "\n";

  return {{ocp.name + "_model.hpp", h.str()}, {ocp.name + "_model.cpp", c.str()}};
}

namespace {

// One function of a generated C API: `<ret> <prefix>_<name>(<params>)`, which
// forwards to the engine's C API template as `g_solver.<call>`.
struct CFunction {
  const char* doc;  // may be empty
  const char* ret;
  const char* name;
  const char* params;
  const char* call;
};

const std::vector<CFunction>& controller_api() {
  static const std::vector<CFunction> f = {
      {"Back to the config's defaults (references, parameters, online data, bounds)\n"
       " * and a zero initial guess.", "int", "init", "void", "init()"},
      {"Stage reference (NY values) of stage in [0, N), or of every stage for -1.", "int", "set_reference",
       "int stage, const double* y", "set_reference(stage, y)"},
      {"", "int", "set_terminal_reference", "const double* yN", "set_terminal_reference(yN)"},
      {"Online data (NOD values) of node in [0, N], or of every node for -1.", "int", "set_online_data",
       "int node, const double* od", "set_online_data(node, od)"},
      {"", "int", "set_parameters", "const double* p", "set_parameters(p)"},
      {"Bounds on every control / state (k >= 1); +-INFINITY for none; lb <= ub.", "int",
       "set_control_bounds", "const double* lb, const double* ub", "set_control_bounds(lb, ub)"},
      {"", "int", "set_state_bounds", "const double* lb, const double* ub", "set_state_bounds(lb, ub)"},
      {"Initial guess: every node at state x.", "int", "initialize_state", "const double* x",
       "initialize_state(x)"},
      {"RTI: linearise and build the QP (no measurement needed yet).", "int", "preparation", "void",
       "preparation()"},
      {"RTI: solve for the measured state x0; writes the first control to u0 (may be NULL).", "int",
       "feedback", "const double* x0, double* u0", "feedback(x0, u0)"},
      {"Shift the trajectory one interval as the next initial guess.", "void", "shift", "void", "shift()"},
      {"Reading never changes the solver.", "int", "get_state", "int node, double* x", "get_state(node, x)"},
      {"", "int", "get_control", "int stage, double* u", "get_control(stage, u)"},
      {"", "double", "get_objective", "void", "objective()"},
      {"", "int", "get_status", "void", "status()"},
      {"", "int", "get_qp_iterations", "void", "qp_iterations()"},
      {"", "double", "get_preparation_time_us", "void", "preparation_us()"},
      {"", "double", "get_feedback_time_us", "void", "feedback_us()"},
  };
  return f;
}

const std::vector<CFunction>& estimator_api() {
  static const std::vector<CFunction> f = {
      {"Back to the config's defaults and an empty window.", "int", "init", "void", "init()"},
      {"Measurement of this sample: NY values, SI, the model's output order.", "int", "push_measurement",
       "const double* z", "push_measurement(z)"},
      {"Plausibility range of measurements (SI); +-INFINITY for none.", "int", "set_measurement_bounds",
       "const double* lb, const double* ub", "set_measurement_bounds(lb, ub)"},
      {"Bounds on every node's state (solver units).", "int", "set_state_bounds",
       "const double* lb, const double* ub", "set_state_bounds(lb, ub)"},
      {"Arrival prior of the window's first node (solver units).", "int", "set_arrival_prior",
       "const double* xbar", "set_arrival_prior(xbar)"},
      {"Arrival cost update: 0 fixed weights (the paper's), 1 filter (EKF-style).", "int",
       "set_arrival_update", "int mode", "set_arrival_update(mode)"},
      {"RTI: move the window, linearise and factorise (before the measurement).", "int", "preparation",
       "void", "preparation()"},
      {"RTI: take the pushed measurement, solve; writes the newest state in SI to x (may be NULL).", "int",
       "feedback", "double* x", "feedback(x)"},
      {"Reading never changes the estimator. Node in [0, window intervals], solver units.", "int",
       "get_state", "int node, double* x", "get_state(node, x)"},
      {"", "int", "get_state_si", "double* x", "get_state_si(x)"},
      {"", "int", "get_parameters_si", "double* p", "get_parameters_si(p)"},
      {"", "int", "get_window_intervals", "void", "window_intervals()"},
      {"", "int", "get_status", "void", "status()"},
      {"", "int", "get_qp_iterations", "void", "qp_iterations()"},
      {"", "double", "get_preparation_time_us", "void", "preparation_us()"},
      {"", "double", "get_feedback_time_us", "void", "feedback_us()"},
  };
  return f;
}

}  // namespace

std::vector<GeneratedFile> emit_solver(const OcpDescription& ocp) {
  const std::string n = ocp.name;
  std::string N = n;
  for (char& c : N) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  const bool estimator = ocp.kind == ProblemKind::kEstimator;
  const std::string source = std::filesystem::path(ocp.source_file).filename().string();
  const std::vector<CFunction>& api = estimator ? estimator_api() : controller_api();
  const std::string what = estimator ? "moving horizon estimator" : "RTI solver";

  std::ostringstream h;
  h << "/* Generated by nmpc-codegen from " << source << ". Do not edit: regenerate. */\n"
    << "/* C API of the " << n << " " << what << ": " << ocp.description << ".\n"
    << " * One instance in static storage. Arrays are in the order of " << n << "_model.hpp\n"
    << " * (names and units there); every int function returns an nmpc_status. */\n"
    << "#ifndef " << N << "_SOLVER_H\n#define " << N << "_SOLVER_H\n\n"
    << "#include \"nmpc/status.h\"\n\n#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n"
    << "enum {\n"
    << "  " << N << "_NX = " << ocp.states.size() << ",\n"
    << "  " << N << "_NU = " << ocp.controls.size() << ",\n"
    << "  " << N << "_NP = " << ocp.parameters.size() << ",\n"
    << "  " << N << "_NOD = " << ocp.online_data.size() << ",\n"
    << "  " << N << "_NY = " << ocp.stage_cost.outputs.size() << ",\n"
    << "  " << N << "_NYN = " << ocp.terminal_cost.outputs.size() << ",\n"
    << "  " << N << "_N = " << ocp.horizon_N << "\n};\n\n";
  for (const CFunction& f : api) {
    if (*f.doc) h << "/* " << f.doc << " */\n";
    h << f.ret << " " << n << "_" << f.name << "(" << f.params << ");\n";
  }
  h << "\n#ifdef __cplusplus\n}\n#endif\n\n#endif /* " << N << "_SOLVER_H */\n";

  std::ostringstream c;
  c << "// Generated by nmpc-codegen from " << source << ". Do not edit: regenerate.\n"
    << "// The engine's " << (estimator ? "MheSolver" : "RtiSolver")
    << " instantiated for this problem, behind the C API.\n"
    << "#include \"" << n << "_solver.h\"\n\n#include \"" << n << "_model.hpp\"\n"
    << (estimator ? "#include \"nmpc/mhe_c_api.hpp\"\n" : "#include \"nmpc/rti_c_api.hpp\"\n") << "\n"
    << "namespace {\n"
    << "using Api = " << (estimator ? "nmpc::MheCApi<nmpc::MheSolver<" : "nmpc::RtiCApi<nmpc::RtiSolver<")
    << "nmpc_generated::" << n << "::Model>>;\n"
    << "Api g_solver;  // static storage: no heap\n"
    << "}  // namespace\n\n"
    << "extern \"C\" {\n";
  for (const CFunction& f : api) {
    c << f.ret << " " << n << "_" << f.name << "(" << f.params << ") { "
      << (std::string(f.ret) == "void" ? "" : "return ") << "g_solver." << f.call << "; }\n";
  }
  c << "}  // extern \"C\"\n";
  return {{n + "_solver.h", h.str()}, {n + "_solver.cpp", c.str()}};
}

void write_files_atomically(const std::string& dir, const std::vector<GeneratedFile>& files) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw std::runtime_error("cannot create " + dir + ": " + ec.message());
  std::vector<std::pair<fs::path, fs::path>> pending;  // (temporary, final)
  auto discard = [&pending] {
    std::error_code ignored;
    for (const auto& p : pending) fs::remove(p.first, ignored);
  };
  for (const GeneratedFile& file : files) {
    const fs::path target = fs::path(dir) / file.name;
    std::ifstream existing(target, std::ios::binary);
    if (existing) {
      std::ostringstream old;
      old << existing.rdbuf();
      if (old.str() == file.contents) continue;
    }
    const fs::path tmp = fs::path(dir) / ("." + file.name + ".tmp" + std::to_string(::getpid()));
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << file.contents;
    out.close();
    pending.emplace_back(tmp, target);
    if (!out) {
      discard();
      throw std::runtime_error("cannot write " + tmp.string());
    }
  }
  for (const auto& [tmp, target] : pending) {
    fs::rename(tmp, target, ec);
    if (ec) {
      discard();
      throw std::runtime_error("cannot rename " + tmp.string() + ": " + ec.message());
    }
  }
}

}  // namespace codegen
