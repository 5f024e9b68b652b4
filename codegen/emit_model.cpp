// The model files of one problem (emit.hpp): <name>_model.hpp with the
// constants, names, bounds and sparsity, <name>_model.cpp with the functions
// printed by the canonical printer (printer.hpp).
#include "emit.hpp"
#include "printer.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <sstream>

namespace codegen {
namespace {

using GiNaC::ex;

constexpr double kInfinity = std::numeric_limits<double>::infinity();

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

std::string int_array(const std::string& name, const std::string& size, const std::vector<int>& values) {
  return "  static constexpr std::array<int, " + size + "> " + name + " = {{" +
         join(values, [](int i) { return std::to_string(i); }) + "}};\n";
}

// The index of the variable an output expression is, verbatim (surrounding
// blanks aside), or -1 when it is any other expression.
int variable_index(const Expression& e, const std::vector<Variable>& vars) {
  const size_t b = e.text.find_first_not_of(" \t"), l = e.text.find_last_not_of(" \t");
  const std::string name = b == std::string::npos ? "" : e.text.substr(b, l - b + 1);
  for (size_t i = 0; i < vars.size(); ++i) {
    if (vars[i].name == name) return static_cast<int>(i);
  }
  return -1;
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

// Whether every structural non-zero of m is a number (no symbol in it).
bool constant_entries(const SparseExpressionMatrix& m) {
  return std::all_of(m.values.begin(), m.values.end(), [](const GiNaC::ex& e) { return GiNaC::is_a<GiNaC::numeric>(e); });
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

// The model functions' state-dependent trigonometry goes through the engine's
// sin_cos (printer.hpp).
std::string function(const std::string& signature, const std::vector<Assignment>& body,
                     const std::vector<const SymbolVector*>& inputs, Scalar scalar, const SymbolVector& state) {
  return "void Model::" + signature + " {\n" + print_function_body(body, inputs, scalar, &state) + "}\n\n";
}

std::string params(const std::vector<std::string>& names, Scalar scalar) {
  const std::string t = scalar_name(scalar);
  std::string s;
  for (size_t i = 0; i < names.size(); ++i) {
    const bool out = names[i].rfind("out_", 0) == 0;
    s += std::string(i ? ", " : "") + "[[maybe_unused]] " + (out ? t + "* " : "const " + t + "* ") +
         names[i];
  }
  return s;
}


}  // namespace

namespace {

std::vector<GeneratedFile> model_files(const OcpDescription& ocp, const SymbolicProblem& sp) {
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
  const Scalar scalar = ocp.scalar;
  const bool single = scalar == Scalar::kFloat;
  const std::string T = scalar_name(scalar);  // the model functions' arrays
  const HoistedBodies hoisted = print_hoisted_bodies(fj, all, sp.x, scalar);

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
    << (single ? "  // The model functions' arrays are float (single-precision arithmetic); the\n"
                 "  // constants below stay double (the solver rounds them once). Absent: double.\n"
                 "  using Scalar = float;\n"
               : "")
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
    << ocp.integrator << " steps per interval\n"
    << "  // QP iteration budgets: interior point, active-set repair before it, polish after it.\n"
    << "  static constexpr int kQpMaxIterations = " << ocp.qp_max_iterations << ";\n"
    << "  static constexpr int kQpRepairIterations = " << ocp.qp_repair_iterations << ";\n"
    << "  static constexpr int kQpPolishIterations = " << ocp.qp_polish_iterations << ";\n\n";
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
    // The measurement z = [terminal outputs (the sensors, kNyN); the last kNu
    // stage outputs (the measured controls)] (nmpc/mhe.hpp): where an entry is
    // a variable itself, its plausibility range is that variable's bounds (SI).
    const size_t nyn = ocp.terminal_cost.outputs.size(), ny = ocp.stage_cost.outputs.size();
    std::vector<int> measured_state;
    std::vector<double> zmin, zmax;
    for (const Expression& e : ocp.terminal_cost.outputs) {
      const int i = variable_index(e, ocp.states);
      measured_state.push_back(i);
      zmin.push_back(i < 0 ? -kInfinity : ocp.states[i].min);
      zmax.push_back(i < 0 ? kInfinity : ocp.states[i].max);
    }
    for (size_t k = nyn; k < ny; ++k) {
      const int i = variable_index(ocp.stage_cost.outputs[k], ocp.controls);
      zmin.push_back(i < 0 ? -kInfinity : ocp.controls[i].min);
      zmax.push_back(i < 0 ? kInfinity : ocp.controls[i].max);
    }
    h << "\n  // Estimator. The measurement z (kNy, SI) is [the terminal outputs' measurement\n"
      << "  // (the sensors); the last kNu stage outputs' (the measured controls)].\n"
      << "  // Terminal output i is state kTerminalOutputState[i] itself (-1: another expression).\n"
      << int_array("kTerminalOutputState", "kNyN", measured_state)
      << "  // Plausibility range of z: the bounds of the variable an entry is, else none (SI).\n"
      << double_array("kMeasurementMin", "kNy", zmin) << double_array("kMeasurementMax", "kNy", zmax)
      << "  // The estimated parameters: the last kNumParameterStates states (zero dynamics).\n"
      << "  static constexpr int kNumParameterStates = " << sp.parameter_states << ";\n"
      << "\n  // Arrival cost and additive process noise, in solver units.\n"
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
    << "  // Every output Jacobian entry a number (outputs linear in x and u): the\n"
    << "  // Gauss-Newton Hessian is the same at every stage (RtiSolver stores it once).\n"
    << "  static constexpr bool kConstantOutputJacobians = "
    << (constant_entries(sp.y_x) && constant_entries(sp.y_u) && constant_entries(sp.y_terminal_x) ? "true" : "false")
    << ";\n"
    << "\n"
    << "  // xdot = f(x, u, p, od)\n"
    << "  static void dynamics(const " << T << "* in_x, const " << T << "* in_u, const " << T << "* in_p,\n"
    << "                       const " << T << "* in_od, " << T << "* out_f);\n"
    << "  // f and its Jacobians d f/d x (kNx x kNx), d f/d u (kNx x kNu), d f/d p (kNx x kNp)\n"
    << "  static void dynamics_jacobian(const " << T << "* in_x, const " << T << "* in_u, const " << T << "* in_p,\n"
    << "                                const " << T << "* in_od, " << T << "* out_f, " << T << "* out_f_x,\n"
    << "                                " << T << "* out_f_u, " << T << "* out_f_p);\n"
    << "  // The same split for integrators: interval_constants() computes the parts that\n"
    << "  // depend on u, p and od only (constant over a shooting interval) into\n"
    << "  // c[kNumIntervalConstants]; dynamics_jacobian() with c reuses them at every stage.\n"
    << "  static constexpr int kNumIntervalConstants = " << hoisted.count << ";\n"
    << "  static void interval_constants(const " << T << "* in_u, const " << T << "* in_p, const " << T << "* in_od,\n"
    << "                                 " << T << "* out_c);\n"
    << "  static void dynamics_jacobian(const " << T << "* in_x, const " << T << "* in_u, const " << T << "* in_p,\n"
    << "                                const " << T << "* in_od, const " << T << "* in_c, " << T << "* out_f,\n"
    << "                                " << T << "* out_f_x, " << T << "* out_f_u, " << T << "* out_f_p);\n"
    << "  // y (kNy) and d y/d x (kNy x kNx), d y/d u (kNy x kNu)\n"
    << "  static void stage_output(const " << T << "* in_x, const " << T << "* in_u, const " << T << "* in_p,\n"
    << "                           const " << T << "* in_od, " << T << "* out_y, " << T << "* out_y_x,\n"
    << "                           " << T << "* out_y_u);\n"
    << "  // yN (kNyN) and d yN/d x (kNyN x kNx)\n"
    << "  static void terminal_output(const " << T << "* in_x, const " << T << "* in_p, const " << T << "* in_od,\n"
    << "                              " << T << "* out_y, " << T << "* out_y_x);\n"
    << "};\n\n}  // namespace " << ns << "\n";

  std::ostringstream c;
  c << "namespace " << ns << " {\n\n"
    << function("dynamics(" + params({"in_x", "in_u", "in_p", "in_od", "out_f"}, scalar) + ")", f, all, scalar, sp.x)
    << "void Model::dynamics_jacobian(" +
           params({"in_x", "in_u", "in_p", "in_od", "out_f", "out_f_x", "out_f_u", "out_f_p"}, scalar) + ") {\n"
    << "  " << T << " c[kNumIntervalConstants > 0 ? kNumIntervalConstants : 1];\n"
    << "  interval_constants(in_u, in_p, in_od, c);\n"
    << "  dynamics_jacobian(in_x, in_u, in_p, in_od, c, out_f, out_f_x, out_f_u, out_f_p);\n}\n\n"
    << "void Model::interval_constants(" + params({"in_u", "in_p", "in_od", "out_c"}, scalar) + ") {\n"
    << hoisted.constants << "}\n\n"
    << "void Model::dynamics_jacobian(" +
           params({"in_x", "in_u", "in_p", "in_od", "in_c", "out_f", "out_f_x", "out_f_u", "out_f_p"}, scalar) + ") {\n"
    << hoisted.main << "}\n\n"
    << function("stage_output(" + params({"in_x", "in_u", "in_p", "in_od", "out_y", "out_y_x",
                                          "out_y_u"}, scalar) + ")", y, all, scalar, sp.x)
    << function("terminal_output(" + params({"in_x", "in_p", "in_od", "out_y", "out_y_x"}, scalar) + ")",
                yN, terminal, scalar, sp.x)
    << "}  // namespace " << ns << "\n";
  const std::string body = c.str();
  const std::string includes = "#include \"" + ocp.name + "_model.hpp\"\n\n#include <cmath>\n" +
                               (uses_sin_cos(body) ? std::string("\n#include \"") + kSinCosHeader + "\"\n" : "") +
                               "\n";

  return {{ocp.name + "_model.hpp", h.str()}, {ocp.name + "_model.cpp", banner + includes + body}};
}

}  // namespace

// The printer's InputError (a constant outside float's range) names no file:
// the OCP file is where the model and its scalar came from.
std::vector<GeneratedFile> emit_model(const OcpDescription& ocp, const SymbolicProblem& sp) {
  try {
    return model_files(ocp, sp);
  } catch (const InputError& e) {
    throw InputError(ocp.source_file + ": " + e.what());
  }
}

}  // namespace codegen
