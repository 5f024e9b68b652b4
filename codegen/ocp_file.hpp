// Reading and validating an OCP file (config/*.yaml) and the model file it names.
//
// The result is a plain OcpDescription: every name declared once, every
// expression syntactically valid and over declared names, every number checked.
// Numbers in the files may be written as constant expressions over the model's
// constants ("0.5*m*g", "-pi/4", "1/0.03"); they are evaluated here.
// The schema is documented in config/README.md.
#pragma once

#include <functional>
#include <limits>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace codegen {

// A malformed input. what() reads "FILE:LINE: message" (LINE where the YAML
// parser knows it), ready to print.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Where a value came from, for messages raised after reading (e.g. by the
// symbolic stage).
struct SourceLocation {
  std::string file;
  int line = 0;  // 1-based; 0 when unknown
  std::string str() const;
};

struct Constant {
  std::string name;
  double value = 0.0;
  std::string unit;
  std::string doc;
};

struct Variable {
  std::string name;
  std::string unit;
  std::string doc;
  double min = -std::numeric_limits<double>::infinity();  // no bound
  double max = std::numeric_limits<double>::infinity();
  double scale = 1.0;        // the solver works with value / scale (states only)
  double default_value = 0.0;  // parameters and online data
};

struct Expression {
  std::string text;
  SourceLocation where;
};

struct NamedExpression {
  std::string name;
  Expression expr;
};

struct LeastSquaresTerm {
  std::vector<Expression> outputs;
  std::vector<double> weights;    // diagonal, >= 0
  std::vector<double> reference;  // default reference, same size
};

struct EstimatorSettings {
  std::vector<double> arrival_weights;        // per state, solver units
  std::vector<double> arrival_prior;          // per state, SI units
  std::vector<double> process_noise_weights;  // per state, solver units
  bool arrival_filter = false;                // arrival_update: filter (else fixed_weights)
};

enum class ProblemKind { kController, kEstimator };

// The floating-point type of the generated model functions and of the solver
// built on them (the OCP file's `scalar`).
enum class Scalar { kDouble, kFloat };

struct OcpDescription {
  std::string name;  // C identifier
  std::string description;
  ProblemKind kind = ProblemKind::kController;
  std::string source_file;  // the OCP file as given
  std::string model_name;
  std::vector<Constant> constants;
  std::vector<Variable> states, controls, parameters, online_data;
  std::vector<NamedExpression> definitions;  // in order; each may use earlier ones
  std::vector<Expression> dynamics;          // one per state, in state order
  LeastSquaresTerm stage_cost, terminal_cost;
  std::optional<EstimatorSettings> estimator;
  int horizon_N = 0;
  double interval_s = 0.0;
  std::string integrator = "rk4";
  int integrator_steps = 0;
  // The QP's iteration budgets (the `qp` section; these defaults without it):
  // interior-point iterations, active-set repair iterations before the
  // interior point (an estimator's default: 20), polish iterations after it.
  int qp_max_iterations = 30;
  int qp_repair_iterations = 8;
  int qp_polish_iterations = 8;
  Scalar scalar = Scalar::kDouble;  // `scalar: double | float`
};

// Reads `ocp_path` and the model file it names (relative to it).
// Throws InputError on any malformed input.
OcpDescription read_ocp_file(const std::string& ocp_path);

// A model file's text and its name in messages.
struct ModelSource {
  std::string text;
  std::string origin;
};
// Gives the model file an OCP file names (its `model:` value, as written);
// throws InputError where there is none.
using ModelLoader = std::function<ModelSource(const std::string& model)>;

// The same from text (read_ocp_file reads the files and calls this; the fuzz
// target tests/fuzz/fuzz_ocp.cpp passes both texts): `origin` names the OCP
// text in messages and becomes source_file. Throws InputError on any
// malformed input.
OcpDescription parse_ocp(const std::string& ocp_text, const std::string& origin,
                         const ModelLoader& load_model);

// `name` and `scalar` replaced (nmpc-codegen --name/--scalar: a float variant
// of a shipped OCP file without a copy of it). Throws InputError for a name
// that is not a C identifier or a scalar other than "double" or "float".
void override_name_and_scalar(OcpDescription& ocp, const std::string& name, const std::string& scalar);

// The functions an expression may call.
const std::vector<std::string>& known_functions();

// Checks the syntax of an expression and returns the identifiers it uses
// (function names excluded). Throws InputError naming `where`, the text and
// the column of the first error.
std::vector<std::string> scan_expression(const Expression& e);

}  // namespace codegen
