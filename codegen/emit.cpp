#include "emit.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <unistd.h>

namespace codegen {
namespace {

using GiNaC::ex;

bool is_leaf(const ex& e) {
  return GiNaC::is_a<GiNaC::symbol>(e) || GiNaC::is_a<GiNaC::numeric>(e) ||
         GiNaC::is_a<GiNaC::constant>(e);
}

double to_double(const ex& e) { return GiNaC::ex_to<GiNaC::numeric>(e.evalf()).to_double(); }

// A printed C expression and whether it must be parenthesised as an operand of
// a product or a power.
struct Printed {
  std::string text;
  bool needs_parens;  // a sum or a leading minus
};

std::string as_operand(const Printed& p) { return p.needs_parens ? "(" + p.text + ")" : p.text; }

// Prints a set of expressions sharing one pool of temporaries.
class CsePrinter {
 public:
  void count(const ex& e) {
    if (is_leaf(e)) return;
    if (++uses_[canon(e)] > 1) return;
    for (size_t i = 0; i < e.nops(); ++i) count(e.op(i));
    // b^2, b^3 and b^1.5 print their base more than once, and a negative power
    // is printed as a division by its base elsewhere: make the base a temporary.
    if (GiNaC::is_a<GiNaC::power>(e) && GiNaC::is_a<GiNaC::numeric>(e.op(1))) {
      const double n = to_double(e.op(1));
      if (n < 0 || n == 2.0 || n == 3.0 || n == 1.5) count(e.op(0));
    }
  }

  Printed print(const ex& e) {
    if (is_leaf(e)) return print_leaf(e);
    const std::string& key = canon(e);
    auto t = temp_of_.find(key);
    if (t != temp_of_.end()) return {t->second, false};
    Printed p = print_node(e);
    auto u = uses_.find(key);
    if (u != uses_.end() && u->second > 1) {
      const std::string name = "tmp" + std::to_string(temp_of_.size());
      temps_ += "  const double " + name + " = " + p.text + ";\n";
      temp_of_.emplace(key, name);
      return {name, false};
    }
    return p;
  }

  const std::string& temps() const { return temps_; }

 private:
  const std::string& canon(const ex& e) {
    auto it = canon_.find(e);
    if (it != canon_.end()) return it->second;
    std::string s;
    if (is_leaf(e)) {
      std::ostringstream os;
      os << e;
      s = os.str();
    } else {
      std::vector<std::string> parts;
      for (size_t i = 0; i < e.nops(); ++i) parts.push_back(canon(e.op(i)));
      const bool commutative = GiNaC::is_a<GiNaC::add>(e) || GiNaC::is_a<GiNaC::mul>(e);
      if (commutative) std::sort(parts.begin(), parts.end());
      if (GiNaC::is_a<GiNaC::add>(e)) s = "+";
      else if (GiNaC::is_a<GiNaC::mul>(e)) s = "*";
      else if (GiNaC::is_a<GiNaC::power>(e)) s = "^";
      else if (GiNaC::is_a<GiNaC::function>(e)) s = GiNaC::ex_to<GiNaC::function>(e).get_name();
      else s = "?";
      s += "(";
      for (size_t i = 0; i < parts.size(); ++i) s += (i ? "," : "") + parts[i];
      s += ")";
    }
    return canon_.emplace(e, std::move(s)).first->second;
  }

  // Operands in canonical order, so that temporaries are numbered the same way
  // in every run.
  std::vector<ex> sorted_operands(const ex& e) {
    std::vector<ex> ops;
    for (size_t i = 0; i < e.nops(); ++i) ops.push_back(e.op(i));
    std::sort(ops.begin(), ops.end(),
              [this](const ex& a, const ex& b) { return canon(a) < canon(b); });
    return ops;
  }

  Printed print_leaf(const ex& e) {
    if (GiNaC::is_a<GiNaC::symbol>(e)) return {GiNaC::ex_to<GiNaC::symbol>(e).get_name(), false};
    const double d = to_double(e);
    return {format_double(d), d < 0};
  }

  Printed print_node(const ex& e) {
    if (GiNaC::is_a<GiNaC::add>(e)) return print_sum(e);
    if (GiNaC::is_a<GiNaC::mul>(e)) return print_product(e);
    if (GiNaC::is_a<GiNaC::power>(e)) return print_power(e.op(0), e.op(1));
    if (GiNaC::is_a<GiNaC::function>(e)) return print_function(e);
    std::ostringstream os;
    os << e;
    throw std::runtime_error("cannot print expression " + os.str());
  }

  Printed print_sum(const ex& e) {
    std::string s;
    for (const ex& term : sorted_operands(e)) {
      const std::string t = print(term).text;
      if (s.empty()) s = t;
      else if (t[0] == '-') s += " - " + t.substr(1);
      else s += " + " + t;
    }
    return {s, true};
  }

  Printed print_product(const ex& e) {
    GiNaC::numeric coeff(1);
    std::vector<std::string> num, den;
    for (const ex& f : sorted_operands(e)) {
      if (GiNaC::is_a<GiNaC::numeric>(f)) {
        coeff *= GiNaC::ex_to<GiNaC::numeric>(f);
      } else if (GiNaC::is_a<GiNaC::power>(f) && GiNaC::is_a<GiNaC::numeric>(f.op(1)) &&
                 GiNaC::ex_to<GiNaC::numeric>(f.op(1)).is_negative()) {
        den.push_back(as_operand(print_power(f.op(0), -f.op(1))));
      } else {
        num.push_back(as_operand(print(f)));
      }
    }
    const double c = coeff.to_double();
    std::string s;
    if (std::fabs(c) != 1.0 || num.empty()) s = format_double(std::fabs(c));
    for (const std::string& n : num) s += (s.empty() ? "" : "*") + n;
    if (!den.empty()) {
      std::string d;
      for (const std::string& f : den) d += (d.empty() ? "" : "*") + f;
      s += "/" + (d.find_first_of("*/") != std::string::npos ? "(" + d + ")" : d);
    }
    if (c < 0) return {"-" + s, true};
    return {s, false};
  }

  Printed print_power(const ex& base, const ex& exponent) {
    const std::string b = as_operand(print(base));
    if (GiNaC::is_a<GiNaC::numeric>(exponent)) {
      const double n = to_double(exponent);
      if (n == 1.0) return {b, false};
      if (n == 2.0) return {b + "*" + b, false};
      if (n == 3.0) return {b + "*" + b + "*" + b, false};
      if (n == 0.5) return {"std::sqrt(" + b + ")", false};
      if (n == 1.5) return {b + "*std::sqrt(" + b + ")", false};
      if (n < 0 && (n == -1.0 || n == -2.0 || n == -3.0 || n == -0.5 || n == -1.5)) {
        const Printed pos = print_power(base, -exponent);
        return {"1.0/" + (pos.text.find('*') != std::string::npos ? "(" + pos.text + ")" : pos.text),
                false};
      }
    }
    return {"std::pow(" + b + ", " + print(exponent).text + ")", false};
  }

  Printed print_function(const ex& e) {
    static const std::map<std::string, std::string> names = {
        {"sin", "std::sin"},   {"cos", "std::cos"},   {"tan", "std::tan"},
        {"asin", "std::asin"}, {"acos", "std::acos"}, {"atan", "std::atan"},
        {"atan2", "std::atan2"}, {"exp", "std::exp"}, {"log", "std::log"},
        {"abs", "std::fabs"},  {"sinh", "std::sinh"}, {"cosh", "std::cosh"},
        {"tanh", "std::tanh"}};
    const std::string name = GiNaC::ex_to<GiNaC::function>(e).get_name();
    auto it = names.find(name);
    if (it == names.end()) throw std::runtime_error("no C++ function for " + name);
    std::string s = it->second + "(";
    for (size_t i = 0; i < e.nops(); ++i) s += (i ? ", " : "") + print(e.op(i)).text;
    return {s + ")", false};
  }

  std::map<ex, std::string, GiNaC::ex_is_less> canon_;
  std::map<std::string, int> uses_;
  std::map<std::string, std::string> temp_of_;
  std::string temps_;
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
  char buf[64];
  const auto result = std::to_chars(buf, buf + sizeof buf, value);  // shortest round trip
  std::string s(buf, result.ptr);
  if (s.find_first_of(".en") == std::string::npos) s += ".0";
  return s;
}

std::string print_function_body(const std::vector<Assignment>& assignments,
                                const std::vector<const SymbolVector*>& inputs) {
  CsePrinter printer;
  for (const Assignment& a : assignments) printer.count(a.value);
  std::vector<std::string> lines;
  for (const Assignment& a : assignments) {
    lines.push_back("  " + a.target + " = " + printer.print(a.value).text + ";\n");
  }
  std::string locals;
  for (const SymbolVector* in : inputs) {
    for (size_t i = 0; i < in->symbols.size(); ++i) {
      const bool used = std::any_of(assignments.begin(), assignments.end(),
                                    [&](const Assignment& a) { return a.value.has(in->symbols[i]); });
      if (used) {
        locals += "  const double " + in->local_names[i] + " = " + in->argument + "[" +
                  std::to_string(i) + "];\n";
      }
    }
  }
  std::string body = locals + printer.temps();
  for (const std::string& l : lines) body += l;
  return body;
}

std::vector<GeneratedFile> emit_model(const OcpDescription& ocp, const SymbolicProblem& sp) {
  const std::string ns = "nmpc_generated::" + ocp.name;
  const bool estimator = ocp.kind == ProblemKind::kEstimator;
  const std::string banner = "// Generated by nmpc-codegen from " +
                             std::filesystem::path(ocp.source_file).filename().string() +
                             " (model " + ocp.model_name + "). Do not edit: regenerate.\n";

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
      << double_array("kProcessNoiseWeight", "kNx", ocp.estimator->process_noise_weights);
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
    << "  // y (kNy) and d y/d x (kNy x kNx), d y/d u (kNy x kNu)\n"
    << "  static void stage_output(const double* in_x, const double* in_u, const double* in_p,\n"
    << "                           const double* in_od, double* out_y, double* out_y_x,\n"
    << "                           double* out_y_u);\n"
    << "  // yN (kNyN) and d yN/d x (kNyN x kNx)\n"
    << "  static void terminal_output(const double* in_x, const double* in_p, const double* in_od,\n"
    << "                              double* out_y, double* out_y_x);\n"
    << "};\n\n}  // namespace " << ns << "\n";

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

  std::ostringstream c;
  c << banner << "#include \"" << ocp.name << "_model.hpp\"\n\n#include <cmath>\n\n"
    << "namespace " << ns << " {\n\n"
    << function("dynamics(" + params({"in_x", "in_u", "in_p", "in_od", "out_f"}) + ")", f, all)
    << function("dynamics_jacobian(" +
                    params({"in_x", "in_u", "in_p", "in_od", "out_f", "out_f_x", "out_f_u",
                            "out_f_p"}) + ")", fj, all)
    << function("stage_output(" + params({"in_x", "in_u", "in_p", "in_od", "out_y", "out_y_x",
                                          "out_y_u"}) + ")", y, all)
    << function("terminal_output(" + params({"in_x", "in_p", "in_od", "out_y", "out_y_x"}) + ")",
                yN, terminal)
    << "}  // namespace " << ns << "\n";

  return {{ocp.name + "_model.hpp", h.str()}, {ocp.name + "_model.cpp", c.str()}};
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
