// The solver files of one problem (emit.hpp): the C API header <name>_solver.h
// and <name>_solver.cpp, which instantiates the engine's solver for the model.
#include "emit.hpp"
#include "printer.hpp"

#include <cctype>
#include <filesystem>
#include <sstream>
#include <string>

namespace codegen {
namespace {

// One function of a generated C API, in two forms: `<ret> <prefix>_solver_<name>(
// <prefix>_solver* solver, <params>)` on an instance and `<ret> <prefix>_<name>(
// <params>)` on the static one; both forward to the engine's C API template as
// `<instance>.api.<call>`.
// In the controllers' table `real` is the solver's scalar (double or float).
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
       "int stage, const real* y", "set_reference(stage, y)"},
      {"", "int", "set_terminal_reference", "const real* yN", "set_terminal_reference(yN)"},
      {"Online data (NOD values) of node in [0, N], or of every node for -1.", "int", "set_online_data",
       "int node, const real* od", "set_online_data(node, od)"},
      {"", "int", "set_parameters", "const real* p", "set_parameters(p)"},
      {"Bounds on every control / state (k >= 1); +-INFINITY for none; lb <= ub.", "int",
       "set_control_bounds", "const real* lb, const real* ub", "set_control_bounds(lb, ub)"},
      {"", "int", "set_state_bounds", "const real* lb, const real* ub", "set_state_bounds(lb, ub)"},
      {"Initial guess: every node at state x.", "int", "initialize_state", "const real* x",
       "initialize_state(x)"},
      {"RTI: linearise and build the QP (no measurement needed yet).", "int", "preparation", "void",
       "preparation()"},
      {"RTI: solve for the measured state x0; writes the first control to u0 (may be NULL).", "int",
       "feedback", "const real* x0, real* u0", "feedback(x0, u0)"},
      {"Shift the trajectory one interval as the next initial guess.", "void", "shift", "void", "shift()"},
      {"Reading never changes the solver.", "int", "get_state", "int node, real* x", "get_state(node, x)"},
      {"", "int", "get_control", "int stage, real* u", "get_control(stage, u)"},
      {"", "real", "get_objective", "void", "objective()"},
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

// `text` with each word `real` replaced by the scalar's name.
std::string with_scalar(const char* text, Scalar scalar) {
  std::string s = text;
  const std::string to = scalar_name(scalar);
  for (size_t i = s.find("real"); i != std::string::npos; i = s.find("real", i)) {
    const bool word = (i == 0 || !std::isalnum(static_cast<unsigned char>(s[i - 1]))) &&
                      (i + 4 == s.size() || !std::isalnum(static_cast<unsigned char>(s[i + 4])));
    if (word) {
      s.replace(i, 4, to);
      i += to.size();
    } else {
      i += 4;
    }
  }
  return s;
}

}  // namespace

std::vector<GeneratedFile> emit_solver(const OcpDescription& ocp, const SymbolicProblem& sp) {
  const std::string n = ocp.name;
  std::string N = n;
  for (char& c : N) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  const bool estimator = ocp.kind == ProblemKind::kEstimator;
  const std::string source = std::filesystem::path(ocp.source_file).filename().string();
  const std::vector<CFunction>& api = estimator ? estimator_api() : controller_api();
  const std::string what = estimator ? "moving horizon estimator" : "RTI solver";

  const std::string type = n + "_solver";  // the opaque instance type
  // The parameter list of the handle-taking variant of f.
  // Getters read the instance only: const.
  // The return type and parameters of f in this problem's scalar.
  const auto ret = [&ocp](const CFunction& f) { return with_scalar(f.ret, ocp.scalar); };
  const auto params = [&ocp](const CFunction& f) { return with_scalar(f.params, ocp.scalar); };
  const auto with_handle = [&type, &params](const CFunction& f) {
    const bool reads = std::string(f.name).rfind("get_", 0) == 0;
    return (reads ? "const " : "") + type + "* solver" +
           (std::string(f.params) == "void" ? "" : std::string(", ") + params(f));
  };

  std::ostringstream h;
  h << "/* Generated by nmpc-codegen from " << source << ". Do not edit: regenerate. */\n"
    << "/* C API of the " << n << " " << what << ": " << ocp.description << ".\n"
    << " * Instances in caller-provided memory, and one in static storage behind the\n"
    << " * functions without a handle. Arrays are in the order of " << n << "_model.hpp\n"
    << " * (names and units there); every int function returns an nmpc_status."
    << (ocp.scalar == Scalar::kFloat ? "\n * The arrays and the objective are float, the solver's own scalar (scalar:\n"
                                       " * float): no conversion inside; the timings are double. */\n"
                                     : " */\n")
    << "#ifndef " << N << "_SOLVER_H\n#define " << N << "_SOLVER_H\n\n"
    << "#include <stddef.h>\n\n#include \"nmpc/status.h\"\n\n#ifdef __cplusplus\nextern \"C\" {\n#endif\n\n"
    << "enum {\n"
    << "  " << N << "_NX = " << ocp.states.size() << ",\n"
    << "  " << N << "_NU = " << ocp.controls.size() << ",\n"
    << "  " << N << "_NP = " << ocp.parameters.size() << ",\n"
    << "  " << N << "_NOD = " << ocp.online_data.size() << ",\n"
    << "  " << N << "_NY = " << ocp.stage_cost.outputs.size() << ",\n"
    << "  " << N << "_NYN = " << ocp.terminal_cost.outputs.size() << ",\n";
  if (estimator) h << "  " << N << "_NPAR = " << sp.parameter_states << ",  /* get_parameters_si: the last NPAR states */\n";
  h
    << "  " << N << "_N = " << ocp.horizon_N << "\n};\n\n"
    << "/* Any number of independent instances, in memory the caller provides (no heap).\n"
    << " * " << n << "_create builds one in mem at the config's defaults (as after init);\n"
    << " * mem must hold " << n << "_sizeof() bytes aligned to " << n << "_alignof(), or nothing\n"
    << " * is built and NULL returned. " << n << "_destroy ends an instance (NULL: nothing\n"
    << " * to do), after which mem is the caller's again. An instance stays where it\n"
    << " * was built: never copy or move its bytes. */\n"
    << "typedef struct " << type << " " << type << ";\n"
    << "size_t " << n << "_sizeof(void);\n"
    << "size_t " << n << "_alignof(void);\n"
    << type << "* " << n << "_create(void* mem, size_t bytes);\n"
    << "void " << n << "_destroy(" << type << "* solver);\n\n"
    << "/* The functions of one instance; solver: from " << n << "_create, not NULL. */\n";
  for (const CFunction& f : api) {
    if (*f.doc) h << "/* " << f.doc << " */\n";
    h << ret(f) << " " << type << "_" << f.name << "(" << with_handle(f) << ");\n";
  }
  h << "\n/* The same functions on the instance in static storage. */\n";
  for (const CFunction& f : api) h << ret(f) << " " << n << "_" << f.name << "(" << params(f) << ");\n";
  h << "\n#ifdef __cplusplus\n}\n#endif\n\n#endif /* " << N << "_SOLVER_H */\n";

  std::ostringstream c;
  c << "// Generated by nmpc-codegen from " << source << ". Do not edit: regenerate.\n"
    << "// The engine's " << (estimator ? "MheSolver" : "RtiSolver")
    << " instantiated for this problem, behind the C API.\n"
    << "#include \"" << n << "_solver.h\"\n\n#include <cstdint>\n#include <new>\n\n#include \"" << n << "_model.hpp\"\n"
    << (estimator ? "#include \"nmpc/mhe_c_api.hpp\"\n" : "#include \"nmpc/rti_c_api.hpp\"\n") << "\n"
    << "struct " << type << " {\n"
    << "  " << (estimator ? "nmpc::MheCApi<nmpc::MheSolver<" : "nmpc::RtiCApi<nmpc::RtiSolver<")
    << "nmpc_generated::" << n << "::Model>> api;\n"
    << "};\n\n"
    << "namespace {\n"
    << type << " g_solver;  // the functions without a handle; static storage: no heap\n"
    << "}  // namespace\n\n"
    << "extern \"C\" {\n"
    << "size_t " << n << "_sizeof(void) { return sizeof(" << type << "); }\n"
    << "size_t " << n << "_alignof(void) { return alignof(" << type << "); }\n"
    << type << "* " << n << "_create(void* mem, size_t bytes) {\n"
    << "  if (mem == nullptr || bytes < sizeof(" << type << ") ||\n"
    << "      reinterpret_cast<std::uintptr_t>(mem) % alignof(" << type << ") != 0) {\n"
    << "    return nullptr;\n"
    << "  }\n"
    << "  return new (mem) " << type << ";\n"
    << "}\n"
    << "void " << n << "_destroy(" << type << "* solver) {\n"
    << "  if (solver != nullptr) solver->~" << type << "();\n"
    << "}\n\n";
  for (const CFunction& f : api) {
    c << ret(f) << " " << type << "_" << f.name << "(" << with_handle(f) << ") { "
      << (std::string(f.ret) == "void" ? "" : "return ") << "solver->api." << f.call << "; }\n";
  }
  c << "\n";
  for (const CFunction& f : api) {
    c << ret(f) << " " << n << "_" << f.name << "(" << params(f) << ") { "
      << (std::string(f.ret) == "void" ? "" : "return ") << "g_solver.api." << f.call << "; }\n";
  }
  c << "}  // extern \"C\"\n";
  return {{n + "_solver.h", h.str()}, {n + "_solver.cpp", c.str()}};
}

}  // namespace codegen
