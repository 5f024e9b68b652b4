// The canonical printer (printer.hpp): GiNaC expressions to a canonical DAG,
// then to straight-line C++ with every shared subexpression a temporary.
#include "printer.hpp"

#include <algorithm>
#include <cfloat>
#include <charconv>
#include <cmath>
#include <functional>
#include <map>
#include <memory>
#include <set>
#include <sstream>
#include <stdexcept>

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
  Dag() = default;
  // Sums that depend on `varying` keep their terms free of it together, as one
  // sub-sum node (when there are two or more, a constant counting as one):
  // hoisted out of the integrator's stages, that sub-sum is one constant
  // instead of one per term (the L-NMPC's angular accelerations: 12 rotor
  // terms each).
  explicit Dag(std::set<std::string> varying) : varying_(std::move(varying)) {}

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
    if (!varying_.empty()) {
      std::map<int, double> varying_terms, free_terms;
      for (const auto& [n, c] : by_node) (depends(n) ? varying_terms : free_terms)[n] += c;
      if (!varying_terms.empty() && free_terms.size() + (constant != 0.0 ? 1 : 0) >= 2) {
        const auto [c, n] = factor_sum(free_terms, constant);
        varying_terms[n] += c;
        return factor_sum(varying_terms, 0.0);
      }
    }
    return factor_sum(by_node, constant);
  }

  // A term's factors: a product's (coefficient 1: convert_product moves the
  // coefficient out), else the node itself.
  std::vector<int> factors_of(int n) const {
    const Node& t = nodes_[n];
    if (t.kind == Node::Kind::kProduct && t.value == 1.0) return t.args;
    return {n};
  }

  // The product of `factors` as a node (kNone: the empty product, 1).
  int make_product(std::vector<int> factors) {
    if (factors.empty()) return kNone;
    if (factors.size() == 1) return factors[0];
    std::sort(factors.begin(), factors.end(), [this](int a, int b) { return nodes_[a].key < nodes_[b].key; });
    Node p{Node::Kind::kProduct, {}, 0, {}, {}, {}};
    p.value = 1.0;
    p.args = factors;
    p.key = "*(";
    for (int f : factors) p.key += nodes_[f].key + ",";
    p.key += ")";
    return intern(std::move(p));
  }

  // make_sum with common factors pulled out, greedily: the factor shared by
  // the most terms (ties: the least key, so the result is canonical) times
  // the sum of those terms' cofactors, repeated until no factor is shared.
  // Expanded sums of products repeat the state's trigonometric factors
  // (the L-NMPC's sin(phi) tan(theta) q + cos(phi) tan(theta) r): factored,
  // each is multiplied once and the cofactor sums are shared between f and
  // its Jacobian.
  std::pair<double, int> factor_sum(const std::map<int, double>& by_node, double constant) {
    std::map<int, int> shared;  // factor -> terms containing it
    for (const auto& [n, c] : by_node) {
      if (c == 0.0) continue;
      std::vector<int> f = factors_of(n);
      std::sort(f.begin(), f.end());
      f.erase(std::unique(f.begin(), f.end()), f.end());
      for (int x : f) ++shared[x];
    }
    int best = kNone;
    for (const auto& [f, count] : shared) {
      if (count < 2) continue;
      if (best == kNone || count > shared[best] || (count == shared[best] && nodes_[f].key < nodes_[best].key)) best = f;
    }
    if (best == kNone) return make_sum(by_node, constant);
    std::map<int, double> with, without;
    double with_constant = 0.0;
    for (const auto& [n, c] : by_node) {
      if (c == 0.0) continue;
      std::vector<int> f = factors_of(n);
      const auto it = std::find(f.begin(), f.end(), best);
      if (it == f.end()) {
        without[n] += c;
        continue;
      }
      f.erase(it);
      const int rest = make_product(std::move(f));
      if (rest == kNone) with_constant += c;
      else with[rest] += c;
    }
    const auto [ci, ni] = factor_sum(with, with_constant);
    if (ci != 0.0) {
      std::vector<int> f = {best};
      if (ni != kNone) {
        const std::vector<int> g = factors_of(ni);
        f.insert(f.end(), g.begin(), g.end());
      }
      without[make_product(std::move(f))] += ci;
    }
    return factor_sum(without, constant);
  }

  // sum_n c_n node(n) + constant, as (sign, node) with the first term positive.
  std::pair<double, int> make_sum(const std::map<int, double>& by_node, double constant) {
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
    return {coeff, make_product(std::move(factors))};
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
    // b^-n (n = 2, 3) as (b^-1)^n: one division, shared with b^-1 where the
    // expressions have both (the L-NMPC's 1/cos(theta) and 1/cos(theta)^2).
    if (numeric_exponent && (n == -2.0 || n == -3.0)) {
      Node inverse{Node::Kind::kPower, {}, 0, {}, {}, {}};
      inverse.args = {nb, as_node({-1.0, kNone})};
      inverse.key = "^(" + nodes_[nb].key + "," + nodes_[inverse.args[1]].key + ")";
      nb = intern(std::move(inverse));
    }
    Node p{Node::Kind::kPower, {}, 0, {}, {}, {}};
    p.args = {nb, as_node(numeric_exponent && (n == -2.0 || n == -3.0) ? std::pair<double, int>{-n, kNone}
                                                                         : convert(e.op(1)))};
    p.key = "^(" + nodes_[p.args[0]].key + "," + nodes_[p.args[1]].key + ")";
    return {outer, intern(std::move(p))};
  }

  // Whether node id depends on a symbol of varying_ (memoised).
  bool depends(int id) {
    auto it = depends_.find(id);
    if (it != depends_.end()) return it->second;
    const Node& n = nodes_[id];
    bool d = n.kind == Node::Kind::kSymbol && varying_.count(n.name);
    for (const auto& t : n.terms) d = d || depends(t.second);
    for (int a : n.args) d = d || depends(a);
    return depends_[id] = d;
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
  std::set<std::string> varying_;
  std::map<int, bool> depends_;
};

// Prints nodes of a Dag, sharing every node used more than once as a temporary.
class CsePrinter {
 public:
  // `external`: nodes computed elsewhere, printed as the given name.
  // `engine_trig`: whether sin and cos of a node are printed as one
  // nmpc::sin_cos (printer.hpp); none: std::sin and std::cos.
  CsePrinter(const Dag& dag, Scalar scalar, std::map<int, std::string> external = {},
             std::function<bool(int)> engine_trig = {})
      : dag_(dag), scalar_(scalar), temp_of_(std::move(external)), engine_trig_(std::move(engine_trig)) {}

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
    if (id == kNone) return {lit(c), c < 0};
    const Printed p = print(id);
    if (c == 1.0) return p;
    if (c == -1.0) return {"-" + as_operand(p), true};
    return {lit(c) + "*" + as_operand(p), c < 0};
  }

  Printed print(int id) {
    const Node& n = dag_[id];
    if (n.kind == Node::Kind::kSymbol) {
      used_symbols_.insert(n.name);
      return {n.name, false};
    }
    if (n.kind == Node::Kind::kNumber) return {lit(n.value), n.value < 0};
    auto t = temp_of_.find(id);
    if (t != temp_of_.end()) return {t->second, false};
    Printed p = print_node(n);
    if (uses_[id] > 1) {
      const std::string name = "tmp" + std::to_string(temps_count_++);
      temps_ += std::string("  const ") + scalar_name(scalar_) + " " + name + " = " + p.text + ";\n";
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
        if (n.value != 0.0) append_term(s, lit(n.value));
        return {s, true};
      }
      case Node::Kind::kProduct: return print_product(n);
      case Node::Kind::kPower: return print_power(n.args[0], n.args[1], false);
      case Node::Kind::kFunction: {
        if ((n.name == "sin" || n.name == "cos") && n.args.size() == 1 && engine_trig_ && engine_trig_(n.args[0])) {
          return {sin_cos_pair(n.args[0]) + (n.name == "sin" ? ".sin" : ".cos"), false};
        }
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
    if (std::fabs(c) != 1.0 || num.empty()) s = lit(std::fabs(c));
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
        return {lit(1.0) + "/" + (pos.find('*') != std::string::npos ? "(" + pos + ")" : pos), false};
      }
      return {"std::pow(" + b + ", " + lit(n) + ")", false};
    }
    const std::string x = print(exponent).text;
    return {"std::pow(" + b + ", " + (negate ? "-(" + x + ")" : x) + ")", false};
  }

  std::string lit(double v) const { return format_literal(v, scalar_); }

  // The name of the nmpc::SinCos of node `arg`, declared with the temporaries
  // where first needed.
  std::string sin_cos_pair(int arg) {
    auto it = sin_cos_of_.find(arg);
    if (it != sin_cos_of_.end()) return it->second;
    const std::string a = print(arg).text;
    const std::string name = "sc" + std::to_string(sin_cos_of_.size());
    temps_ += "  const nmpc::SinCos " + name + " = nmpc::sin_cos(" + a + ");\n";
    return sin_cos_of_.emplace(arg, name).first->second;
  }

  const Dag& dag_;
  Scalar scalar_;
  std::map<int, int> uses_;
  std::map<int, std::string> temp_of_;
  std::function<bool(int)> engine_trig_;
  std::map<int, std::string> sin_cos_of_;
  std::string temps_;
  int temps_count_ = 0;
  std::set<std::string> used_symbols_;
};

// Whether each node depends on any of `symbols` (memoised over the DAG).
class Dependence {
 public:
  Dependence(const Dag& dag, std::set<std::string> symbols) : dag_(dag), symbols_(std::move(symbols)) {}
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
  std::set<std::string> symbols_;
  std::map<int, bool> memo_;
};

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

std::string format_literal(double value, Scalar scalar) {
  if (scalar == Scalar::kDouble) return format_double(value);
  // The front end refuses the model's own constants outside float's normal
  // range (symbolic.cpp); one the algebra derives (a product of such
  // constants in a Jacobian) is the user's model too, so an InputError.
  const float f = static_cast<float>(value);
  if (!std::isfinite(f) || (value != 0.0 && std::fabs(f) < FLT_MIN)) {
    throw InputError("the generated code needs the constant " + format_double(value) +
                     ", outside the range of a normal float (scalar: float): rescale the model's units");
  }
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof buf, f);  // shortest float round trip
  std::string s(buf, result.ptr);
  if (s.find_first_of(".en") == std::string::npos) s += ".0";
  return s + "f";
}

bool uses_sin_cos(const std::string& body) { return body.find("nmpc::sin_cos(") != std::string::npos; }

const char* scalar_name(Scalar scalar) { return scalar == Scalar::kFloat ? "float" : "double"; }

namespace {

std::string locals_for(const std::set<std::string>& used, const std::vector<const SymbolVector*>& inputs,
                       Scalar scalar) {
  std::string locals;
  for (const SymbolVector* in : inputs) {
    for (size_t i = 0; i < in->symbols.size(); ++i) {
      if (used.count(in->local_names[i])) {
        locals += std::string("  const ") + scalar_name(scalar) + " " + in->local_names[i] + " = " + in->argument + "[" + std::to_string(i) + "];\n";
      }
    }
  }
  return locals;
}

// tan(a) is printed as sin(a)/cos(a): a model with tan(a) has sin(a) or cos(a)
// in its Jacobian (d tan/da = 1/cos^2), and the compiler evaluates sin and cos of
// one argument in one sincos call, so tan would be a second libm call on the
// same argument (the L-NMPC's tan(theta): 240 calls per preparation).
GiNaC::ex without_tan(GiNaC::ex e) {
  const GiNaC::ex a = GiNaC::wild(0);
  while (e.has(GiNaC::tan(a))) e = e.subs(GiNaC::tan(a) == GiNaC::sin(a) / GiNaC::cos(a));
  return e;
}

// Converts the assignments into one Dag. Expanded sums of products are
// canonical up to the order of their operands, which Dag sorts; GiNaC's
// unexpanded forms depend on its run-dependent order.
std::vector<std::pair<double, int>> convert_all(Dag& dag, const std::vector<Assignment>& assignments) {
  std::vector<std::pair<double, int>> values;
  for (const Assignment& a : assignments) values.push_back(dag.convert(without_tan(a.value).expand()));
  return values;
}

// The engine's sin_cos for the double models' trigonometry of `state`
// (scalar code evaluating both kernels inline; the L-NMPC's sin and cos of
// phi and theta at every integrator stage): none for float models, whose
// std::sin/std::cos are the single-precision ones, and none for trigonometry
// free of the state, which the integrator hoists per interval.
std::function<bool(int)> engine_trig_of(const Dag& dag, const SymbolVector* state, Scalar scalar) {
  if (state == nullptr || scalar != Scalar::kDouble) return {};
  auto depends = std::make_shared<Dependence>(
      dag, std::set<std::string>(state->local_names.begin(), state->local_names.end()));
  return [depends](int id) { return (*depends)(id); };
}

std::string print_assignments(const Dag& dag, const std::vector<Assignment>& assignments,
                              const std::vector<std::pair<double, int>>& values,
                              const std::vector<const SymbolVector*>& inputs, Scalar scalar,
                              std::map<int, std::string> external = {}, const SymbolVector* state = nullptr) {
  CsePrinter printer(dag, scalar, std::move(external), engine_trig_of(dag, state, scalar));
  for (const auto& v : values) printer.count(v.second);
  std::string lines;
  for (size_t i = 0; i < assignments.size(); ++i) {
    lines += "  " + assignments[i].target + " = " + printer.print_scaled(values[i].first, values[i].second).text + ";\n";
  }
  return locals_for(printer.used_symbols(), inputs, scalar) + printer.temps() + lines;
}

}  // namespace

std::string print_function_body(const std::vector<Assignment>& assignments,
                                const std::vector<const SymbolVector*>& inputs, Scalar scalar,
                                const SymbolVector* state) {
  Dag dag;
  const auto values = convert_all(dag, assignments);
  return print_assignments(dag, assignments, values, inputs, scalar, {}, state);
}

HoistedBodies print_hoisted_bodies(const std::vector<Assignment>& assignments,
                                   const std::vector<const SymbolVector*>& inputs,
                                   const SymbolVector& varying, Scalar scalar) {
  std::set<std::string> varying_names(varying.local_names.begin(), varying.local_names.end());
  Dag dag(varying_names);
  const auto values = convert_all(dag, assignments);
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
  out.constants = print_assignments(dag, constant_assignments, constant_values, constant_inputs, scalar);
  out.main = print_assignments(dag, assignments, values, inputs, scalar, external, &varying);
  return out;
}

}  // namespace codegen
