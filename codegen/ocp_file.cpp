#include "ocp_file.hpp"

#include "symbolic.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <iterator>
#include <set>

namespace codegen {

std::string SourceLocation::str() const {
  return line > 0 ? file + ":" + std::to_string(line) : file;
}

const std::vector<std::string>& known_functions() {
  static const std::vector<std::string> names = {"sin",  "cos", "tan", "asin", "acos",
                                                 "atan", "atan2", "exp", "log", "sqrt",
                                                 "abs",  "sinh", "cosh", "tanh"};
  return names;
}

namespace {

// A recursive-descent check of the expression grammar GiNaC's parser accepts
// (restricted to what the printer supports), for messages with a column:
//   sum     := product (('+'|'-') product)*
//   product := unary (('*'|'/') unary)*
//   unary   := ('+'|'-') unary | power
//   power   := primary ('^' unary)?
//   primary := number | name | name '(' sum (',' sum)* ')' | '(' sum ')'
class ExpressionScanner {
 public:
  explicit ExpressionScanner(const Expression& e) : e_(e), s_(e.text) {}

  std::vector<std::string> run() {
    skip_space();
    if (pos_ >= s_.size()) fail("empty expression");
    sum();
    if (pos_ < s_.size()) fail("unexpected '" + std::string(1, s_[pos_]) + "'");
    return names_;
  }

 private:
  [[noreturn]] void fail(const std::string& what) {
    throw InputError(e_.where.str() + ": " + what + " at column " + std::to_string(pos_ + 1) +
                     " of expression '" + s_ + "'\n    " + s_ + "\n    " +
                     std::string(pos_, ' ') + "^");
  }
  void skip_space() {
    while (pos_ < s_.size() && std::isspace(static_cast<unsigned char>(s_[pos_]))) ++pos_;
  }
  bool accept(char c) {
    skip_space();
    if (pos_ < s_.size() && s_[pos_] == c) {
      ++pos_;
      skip_space();
      return true;
    }
    return false;
  }
  void sum() {
    product();
    while (accept('+') || accept('-')) product();
  }
  void product() {
    unary();
    while (true) {
      skip_space();
      if (pos_ + 1 < s_.size() && s_[pos_] == '*' && s_[pos_ + 1] == '*') fail("'**' is not an operator (use '^')");
      if (!(accept('*') || accept('/'))) break;
      unary();
    }
  }
  void unary() {
    if (accept('+') || accept('-')) return unary();
    power();
  }
  void power() {
    primary();
    if (accept('^')) unary();
  }
  void primary() {
    skip_space();
    if (pos_ >= s_.size()) fail("expression ends too early");
    const char c = s_[pos_];
    if (std::isdigit(static_cast<unsigned char>(c)) || c == '.') return number();
    if (std::isalpha(static_cast<unsigned char>(c)) || c == '_') return name();
    if (accept('(')) {
      sum();
      if (!accept(')')) fail("missing ')'");
      return;
    }
    fail("unexpected '" + std::string(1, c) + "'");
  }
  void number() {
    const size_t start = pos_;
    while (pos_ < s_.size() && std::isdigit(static_cast<unsigned char>(s_[pos_]))) ++pos_;
    if (pos_ < s_.size() && s_[pos_] == '.') ++pos_;
    while (pos_ < s_.size() && std::isdigit(static_cast<unsigned char>(s_[pos_]))) ++pos_;
    if (pos_ == start + 1 && s_[start] == '.') { pos_ = start; fail("malformed number"); }
    if (pos_ < s_.size() && (s_[pos_] == 'e' || s_[pos_] == 'E')) {
      ++pos_;
      if (pos_ < s_.size() && (s_[pos_] == '+' || s_[pos_] == '-')) ++pos_;
      if (pos_ >= s_.size() || !std::isdigit(static_cast<unsigned char>(s_[pos_]))) fail("malformed number");
      while (pos_ < s_.size() && std::isdigit(static_cast<unsigned char>(s_[pos_]))) ++pos_;
    }
    if (pos_ < s_.size() && (std::isalpha(static_cast<unsigned char>(s_[pos_])) || s_[pos_] == '_')) {
      fail("a number followed by a name (missing '*'?)");
    }
    skip_space();
  }
  void name() {
    const size_t start = pos_;
    while (pos_ < s_.size() && (std::isalnum(static_cast<unsigned char>(s_[pos_])) || s_[pos_] == '_')) ++pos_;
    const std::string id = s_.substr(start, pos_ - start);
    const auto& fns = known_functions();
    const bool is_function = std::find(fns.begin(), fns.end(), id) != fns.end();
    skip_space();
    if (pos_ < s_.size() && s_[pos_] == '(') {
      if (!is_function) { pos_ = start; fail("unknown function '" + id + "'"); }
      accept('(');
      sum();
      while (accept(',')) sum();
      if (!accept(')')) fail("missing ')' after the arguments of " + id);
      return;
    }
    if (is_function) { pos_ = start; fail("function '" + id + "' used without arguments"); }
    columns_.push_back(start);
    names_.push_back(id);
  }

  const Expression& e_;
  const std::string& s_;
  size_t pos_ = 0;
  std::vector<std::string> names_;
  std::vector<size_t> columns_;
};

// Reads one file's text with positions for messages.
class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}

  YAML::Node load(const std::string& text) {
    try {
      return YAML::Load(text);
    } catch (const YAML::ParserException& e) {
      throw InputError(file_ + ":" + std::to_string(e.mark.line + 1) + ": YAML syntax error: " + e.msg);
    }
  }

  SourceLocation where(const YAML::Node& n) const {
    return {file_, n.Mark().is_null() ? 0 : n.Mark().line + 1};
  }

  [[noreturn]] void fail(const YAML::Node& n, const std::string& what) const {
    throw InputError(where(n).str() + ": " + what);
  }

  // Rejects unknown keys and missing required ones.
  void check_map(const YAML::Node& n, const std::string& what, const std::set<std::string>& required,
                 const std::set<std::string>& optional) const {
    if (!n.IsMap()) fail(n, what + " must be a map");
    for (const auto& kv : n) {
      const std::string key = kv.first.Scalar();
      if (!required.count(key) && !optional.count(key)) {
        std::string allowed;
        for (const auto& k : required) allowed += " " + k;
        for (const auto& k : optional) allowed += " " + k;
        fail(kv.first, "unknown key '" + key + "' in " + what + " (allowed:" + allowed + ")");
      }
    }
    for (const std::string& key : required) {
      if (!n[key]) fail(n, "missing key '" + key + "' in " + what);
    }
  }

  std::string string(const YAML::Node& n, const std::string& what) const {
    if (!n.IsScalar()) fail(n, what + " must be a string");
    return n.Scalar();
  }

  int non_negative_int(const YAML::Node& n, const std::string& what) const {
    int v = 0;
    if (!n.IsScalar() || !YAML::convert<int>::decode(n, v)) fail(n, what + " must be an integer");
    if (v < 0) fail(n, what + " must not be negative, got " + n.Scalar());
    return v;
  }

  int positive_int(const YAML::Node& n, const std::string& what) const {
    int v = 0;
    if (!n.IsScalar() || !YAML::convert<int>::decode(n, v)) fail(n, what + " must be an integer");
    if (v <= 0) fail(n, what + " must be positive, got " + n.Scalar());
    return v;
  }

  Expression expression(const YAML::Node& n, const std::string& what) const {
    if (!n.IsScalar()) fail(n, what + " must be an expression (a string or a number)");
    return {n.Scalar(), where(n)};
  }

  // A number, or a constant expression over the model constants.
  double number(const YAML::Node& n, const std::string& what, const std::vector<Constant>& constants) const {
    if (!n.IsScalar()) fail(n, what + " must be a number");
    double v = 0;
    if (YAML::convert<double>::decode(n, v) && std::isfinite(v)) return v;
    const Expression e = expression(n, what);
    for (const std::string& id : scan_expression(e)) {
      const bool known = id == "pi" || std::any_of(constants.begin(), constants.end(),
                                                   [&](const Constant& c) { return c.name == id; });
      if (!known) fail(n, what + " '" + e.text + "' uses '" + id + "', which is not a model constant");
    }
    return evaluate_constant(e, constants);
  }

  std::vector<double> numbers(const YAML::Node& n, const std::string& what, size_t size,
                              const std::vector<Constant>& constants) const {
    if (!n.IsSequence()) fail(n, what + " must be a list");
    if (n.size() != size) {
      fail(n, what + " has " + std::to_string(n.size()) + " entries, expected " + std::to_string(size));
    }
    std::vector<double> out;
    for (const auto& item : n) out.push_back(number(item, what + " entry", constants));
    return out;
  }

  const std::string& file() const { return file_; }

 private:
  std::string file_;
};

const std::set<std::string>& reserved_names() {
  static const std::set<std::string> names = [] {
    std::set<std::string> s = {"pi", "Pi", "in_x", "in_u", "in_p", "in_od", "Model", "std", "kInf",
                               // C++ keywords and literals a variable name could collide with
                               "alignas", "alignof", "and", "asm", "auto", "bool", "break", "case",
                               "catch", "char", "class", "const", "constexpr", "continue",
                               "default", "delete", "do", "double", "else", "enum", "explicit",
                               "extern", "false", "float", "for", "friend", "goto", "if", "inline",
                               "int", "long", "namespace", "new", "not", "operator", "or", "private",
                               "protected", "public", "register", "return", "short", "signed",
                               "sizeof", "static", "struct", "switch", "template", "this", "throw",
                               "true", "try", "typedef", "typename", "union", "unsigned", "using",
                               "virtual", "void", "volatile", "while", "xor", "NAN", "INFINITY"};
    for (const auto& f : known_functions()) s.insert(f);
    return s;
  }();
  return names;
}

bool is_identifier(const std::string& s) {
  if (s.empty() || !(std::isalpha(static_cast<unsigned char>(s[0])) || s[0] == '_')) return false;
  return std::all_of(s.begin(), s.end(),
                     [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_'; });
}

// Tracks every declared name, for duplicates and for the names an expression may use.
class NameTable {
 public:
  explicit NameTable(const Reader& r) : r_(r) {}

  void declare(const YAML::Node& n, const std::string& name, const std::string& kind) {
    if (!is_identifier(name)) r_.fail(n, "'" + name + "' is not a valid name (letters, digits, '_')");
    if (reserved_names().count(name) || (name.rfind("tmp", 0) == 0) || name.rfind("out_", 0) == 0 ||
        (name.size() > 7 && name.compare(name.size() - 7, 7, "_scaled") == 0)) {
      r_.fail(n, "'" + name + "' is a reserved name");
    }
    auto [it, fresh] = kinds_.emplace(name, kind);
    if (!fresh) r_.fail(n, "duplicate name '" + name + "' (already declared as " + it->second + ")");
  }

  // Throws unless every name `e` uses is declared and allowed.
  void check_uses(const Expression& e, const std::set<std::string>& forbidden_kinds,
                  const std::string& context) const {
    for (const std::string& id : scan_expression(e)) {
      if (id == "pi") continue;
      auto it = kinds_.find(id);
      if (it == kinds_.end()) {
        throw InputError(e.where.str() + ": " + context + " '" + e.text + "' uses '" + id +
                         "', which is not declared");
      }
      if (forbidden_kinds.count(it->second)) {
        throw InputError(e.where.str() + ": " + context + " '" + e.text + "' uses " + it->second +
                         " '" + id + "', which is not allowed there");
      }
    }
  }

  std::string kind_of(const std::string& name) const {
    auto it = kinds_.find(name);
    return it == kinds_.end() ? "" : it->second;
  }

 private:
  const Reader& r_;
  std::map<std::string, std::string> kinds_;
};

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open file");
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::vector<Constant> read_model(const ModelSource& source, std::string& model_name) {
  Reader r(source.origin);
  const YAML::Node root = r.load(source.text);
  r.check_map(root, "the model file", {"name", "constants"}, {"limits", "description"});
  model_name = r.string(root["name"], "name");
  const YAML::Node cs = root["constants"];
  if (!cs.IsMap()) r.fail(cs, "constants must be a map of name: {value, unit, doc}");
  std::vector<Constant> constants;
  std::set<std::string> seen;
  for (const auto& kv : cs) {
    Constant c;
    c.name = kv.first.Scalar();
    if (!is_identifier(c.name) || reserved_names().count(c.name)) {
      r.fail(kv.first, "'" + c.name + "' is not a valid constant name");
    }
    if (!seen.insert(c.name).second) r.fail(kv.first, "duplicate constant '" + c.name + "'");
    const YAML::Node v = kv.second;
    if (v.IsScalar()) {
      c.value = r.number(v, "constant " + c.name, constants);
    } else {
      r.check_map(v, "constant " + c.name, {"value"}, {"unit", "doc"});
      c.value = r.number(v["value"], "constant " + c.name, constants);
      if (v["unit"]) c.unit = r.string(v["unit"], "unit");
      if (v["doc"]) c.doc = r.string(v["doc"], "doc");
    }
    constants.push_back(c);
  }
  if (root["limits"] && !root["limits"].IsMap()) r.fail(root["limits"], "limits must be a map");
  return constants;
}

}  // namespace

std::vector<std::string> scan_expression(const Expression& e) { return ExpressionScanner(e).run(); }

OcpDescription read_ocp_file(const std::string& ocp_path) {
  return parse_ocp(read_text(ocp_path), ocp_path, [&](const std::string& model) {
    const std::string path = (std::filesystem::path(ocp_path).parent_path() / model).string();
    return ModelSource{read_text(path), path};
  });
}

OcpDescription parse_ocp(const std::string& ocp_text, const std::string& origin,
                         const ModelLoader& load_model) {
  Reader r(origin);
  const YAML::Node root = r.load(ocp_text);
  r.check_map(root, "the OCP file",
              {"name", "kind", "model", "states", "controls", "dynamics", "cost", "horizon", "integrator"},
              {"description", "parameters", "online_data", "definitions", "estimator", "qp", "scalar"});
  OcpDescription ocp;
  ocp.source_file = origin;
  ocp.name = r.string(root["name"], "name");
  if (!is_identifier(ocp.name)) r.fail(root["name"], "name '" + ocp.name + "' is not a C identifier");
  if (root["description"]) ocp.description = r.string(root["description"], "description");
  const std::string kind = r.string(root["kind"], "kind");
  if (root["scalar"]) {
    const std::string scalar = r.string(root["scalar"], "scalar");
    if (scalar == "float") ocp.scalar = Scalar::kFloat;
    else if (scalar != "double") r.fail(root["scalar"], "scalar must be 'double' or 'float', got '" + scalar + "'");
  }
  if (kind == "controller") ocp.kind = ProblemKind::kController;
  else if (kind == "estimator") ocp.kind = ProblemKind::kEstimator;
  else r.fail(root["kind"], "kind must be 'controller' or 'estimator', got '" + kind + "'");

  ocp.constants = read_model(load_model(r.string(root["model"], "model")), ocp.model_name);

  NameTable names(r);
  for (const Constant& c : ocp.constants) names.declare(root["model"], c.name, "model constant");

  // Variables: a list of maps {name, unit, doc, min, max, scale, default}.
  auto read_vars = [&](const char* key, const std::string& kind_name, bool bounds, bool scale,
                       bool with_default) {
    std::vector<Variable> out;
    const YAML::Node list = root[key];
    if (!list) return out;
    if (!list.IsSequence()) r.fail(list, std::string(key) + " must be a list");
    std::set<std::string> optional = {"unit", "doc"};
    if (bounds) optional.insert({"min", "max"});
    if (scale) optional.insert("scale");
    if (with_default) optional.insert("default");
    for (const auto& item : list) {
      r.check_map(item, std::string("an entry of ") + key, {"name"}, optional);
      Variable v;
      v.name = r.string(item["name"], "name");
      names.declare(item["name"], v.name, kind_name);
      if (item["unit"]) v.unit = r.string(item["unit"], "unit");
      if (item["doc"]) v.doc = r.string(item["doc"], "doc");
      if (item["min"]) v.min = r.number(item["min"], "min of " + v.name, ocp.constants);
      if (item["max"]) v.max = r.number(item["max"], "max of " + v.name, ocp.constants);
      if (v.min > v.max) {
        r.fail(item, "lower bound of " + v.name + " (" + std::to_string(v.min) +
                         ") is above its upper bound (" + std::to_string(v.max) + ")");
      }
      if (item["scale"]) {
        v.scale = r.number(item["scale"], "scale of " + v.name, ocp.constants);
        if (!(v.scale > 0)) r.fail(item["scale"], "scale of " + v.name + " must be positive");
      }
      if (item["default"]) v.default_value = r.number(item["default"], "default of " + v.name, ocp.constants);
      out.push_back(v);
    }
    return out;
  };
  ocp.states = read_vars("states", "state", true, true, false);
  ocp.controls = read_vars("controls", "control", true, false, false);
  ocp.parameters = read_vars("parameters", "parameter", false, false, true);
  ocp.online_data = read_vars("online_data", "online data", false, false, true);
  if (ocp.states.empty()) r.fail(root["states"], "at least one state is needed");

  if (const YAML::Node defs = root["definitions"]) {
    if (!defs.IsMap()) r.fail(defs, "definitions must be a map of name: expression");
    for (const auto& kv : defs) {
      NamedExpression d{kv.first.Scalar(), r.expression(kv.second, "definition")};
      names.check_uses(d.expr, {}, "definition of " + d.name);
      names.declare(kv.first, d.name, "definition");  // after: no self-reference
      ocp.definitions.push_back(d);
    }
  }

  const YAML::Node dyn = root["dynamics"];
  if (!dyn.IsMap()) r.fail(dyn, "dynamics must be a map of state: derivative expression");
  std::map<std::string, Expression> rhs;
  for (const auto& kv : dyn) {
    const std::string s = kv.first.Scalar();
    if (names.kind_of(s) != "state") r.fail(kv.first, "dynamics given for '" + s + "', which is not a state");
    if (rhs.count(s)) r.fail(kv.first, "dynamics of '" + s + "' given twice");
    rhs[s] = r.expression(kv.second, "dynamics of " + s);
    names.check_uses(rhs[s], {}, "dynamics of " + s);
  }
  for (const Variable& s : ocp.states) {
    if (!rhs.count(s.name)) r.fail(dyn, "missing dynamics of state '" + s.name + "'");
    ocp.dynamics.push_back(rhs[s.name]);
  }

  const YAML::Node cost = root["cost"];
  r.check_map(cost, "cost", {"stage", "terminal"}, {});
  auto read_ls = [&](const YAML::Node& n, const std::string& what, bool terminal) {
    LeastSquaresTerm t;
    r.check_map(n, what, {"outputs", "weights"}, {"reference"});
    const YAML::Node outs = n["outputs"];
    if (!outs.IsSequence() || outs.size() == 0) r.fail(outs, what + " outputs must be a non-empty list");
    for (const auto& o : outs) {
      t.outputs.push_back(r.expression(o, what + " output"));
      names.check_uses(t.outputs.back(), terminal ? std::set<std::string>{"control"} : std::set<std::string>{},
                       what + " output");
    }
    t.weights = r.numbers(n["weights"], what + " weights", outs.size(), ocp.constants);
    for (size_t i = 0; i < t.weights.size(); ++i) {
      if (t.weights[i] < 0) r.fail(n["weights"][i], what + " weight " + std::to_string(i) + " is negative");
    }
    t.reference = n["reference"] ? r.numbers(n["reference"], what + " reference", outs.size(), ocp.constants)
                                 : std::vector<double>(outs.size(), 0.0);
    return t;
  };
  ocp.stage_cost = read_ls(cost["stage"], "stage cost", false);
  ocp.terminal_cost = read_ls(cost["terminal"], "terminal cost", true);

  const YAML::Node est = root["estimator"];
  if (ocp.kind == ProblemKind::kEstimator) {
    if (!est) r.fail(root, "missing key 'estimator' (required for kind estimator)");
    r.check_map(est, "estimator", {"arrival_weights", "arrival_prior", "process_noise_weights"}, {"arrival_update"});
    EstimatorSettings e;
    const size_t nx = ocp.states.size();
    e.arrival_weights = r.numbers(est["arrival_weights"], "arrival_weights", nx, ocp.constants);
    e.arrival_prior = r.numbers(est["arrival_prior"], "arrival_prior", nx, ocp.constants);
    e.process_noise_weights = r.numbers(est["process_noise_weights"], "process_noise_weights", nx, ocp.constants);
    if (est["arrival_update"]) {
      const std::string mode = r.string(est["arrival_update"], "arrival_update");
      if (mode != "fixed_weights" && mode != "filter")
        r.fail(est["arrival_update"], "arrival_update must be 'fixed_weights' or 'filter', not '" + mode + "'");
      e.arrival_filter = mode == "filter";
    }
    for (const char* key : {"arrival_weights", "process_noise_weights"}) {
      const auto& w = std::string(key) == "arrival_weights" ? e.arrival_weights : e.process_noise_weights;
      for (size_t i = 0; i < nx; ++i) {
        if (!(w[i] > 0)) r.fail(est[key][i], std::string(key) + " entry " + std::to_string(i) + " must be positive");
      }
    }
    // The measurement layout of nmpc/mhe.hpp: the stage outputs are the sensors'
    // (as many as the terminal outputs), then the measured controls'.
    if (ocp.stage_cost.outputs.size() != ocp.terminal_cost.outputs.size() + ocp.controls.size())
      r.fail(cost["stage"], "an estimator's stage outputs are its terminal outputs' sensors and then the measured "
                            "controls: expected " + std::to_string(ocp.terminal_cost.outputs.size()) + " + " +
                            std::to_string(ocp.controls.size()) + " stage outputs, got " +
                            std::to_string(ocp.stage_cost.outputs.size()));
    ocp.estimator = e;
  } else if (est) {
    r.fail(est, "'estimator' is only allowed with kind estimator");
  }

  const YAML::Node hz = root["horizon"];
  r.check_map(hz, "horizon", {"N", "interval_s"}, {});
  ocp.horizon_N = r.positive_int(hz["N"], "horizon N");
  ocp.interval_s = r.number(hz["interval_s"], "horizon interval_s", ocp.constants);
  if (!(ocp.interval_s > 0)) r.fail(hz["interval_s"], "horizon interval_s must be positive");

  const YAML::Node in = root["integrator"];
  r.check_map(in, "integrator", {"method", "steps"}, {});
  ocp.integrator = r.string(in["method"], "integrator method");
  if (ocp.integrator != "rk4") r.fail(in["method"], "integrator method must be 'rk4', got '" + ocp.integrator + "'");
  ocp.integrator_steps = r.positive_int(in["steps"], "integrator steps");

  // The estimator's active set holds up to 6 bounded states per node: its
  // iteration gets more room by default.
  if (ocp.kind == ProblemKind::kEstimator) ocp.qp_repair_iterations = 20;
  if (const YAML::Node qp = root["qp"]) {
    r.check_map(qp, "qp", {}, {"max_iterations", "repair_iterations", "polish_iterations"});
    if (qp["max_iterations"]) ocp.qp_max_iterations = r.positive_int(qp["max_iterations"], "qp max_iterations");
    if (qp["repair_iterations"])
      ocp.qp_repair_iterations = r.non_negative_int(qp["repair_iterations"], "qp repair_iterations");
    if (qp["polish_iterations"])
      ocp.qp_polish_iterations = r.non_negative_int(qp["polish_iterations"], "qp polish_iterations");
  }
  if (ocp.scalar == Scalar::kFloat && ocp.kind == ProblemKind::kEstimator)
    r.fail(root["scalar"], "scalar: float is for controllers; the estimator (MheSolver) is double only");
  return ocp;
}

void override_name_and_scalar(OcpDescription& ocp, const std::string& name, const std::string& scalar) {
  if (!name.empty()) {
    if (!is_identifier(name)) throw InputError("--name '" + name + "' is not a C identifier");
    ocp.name = name;
  }
  if (scalar.empty()) return;
  if (scalar == "float") ocp.scalar = Scalar::kFloat;
  else if (scalar == "double") ocp.scalar = Scalar::kDouble;
  else throw InputError("--scalar must be 'double' or 'float', got '" + scalar + "'");
  if (ocp.scalar == Scalar::kFloat && ocp.kind == ProblemKind::kEstimator)
    throw InputError("--scalar float is for controllers; the estimator (MheSolver) is double only");
}

}  // namespace codegen
