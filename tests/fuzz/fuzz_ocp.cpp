// Fuzz target of nmpc-codegen's front to back: the input is a model file and an
// OCP file, split at the first NUL byte (model first; without one, all of it is
// the OCP file and the model is empty). It runs what `nmpc-codegen --check`
// runs: parse_ocp, build_symbolic, emit_model, emit_solver.
// Properties: the only exception is InputError (ocp_file.hpp), and its message
// starts with the name of the file at fault; on success the description is
// consistent (one dynamics per state, finite numbers, bounds ordered, positive
// scales, weights and horizon) and every generated file is non-empty.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "emit.hpp"
#include "ocp_file.hpp"
#include "symbolic.hpp"

namespace {

const char* const kOcpOrigin = "ocp.yaml";
const char* const kModelOrigin = "model.yaml";

[[noreturn]] void violated(const std::string& what) {
  std::fprintf(stderr, "fuzz_ocp: %s\n", what.c_str());
  std::abort();
}

void check(bool property, const std::string& what) {
  if (!property) violated(what);
}

bool starts_with(const std::string& s, const std::string& prefix) { return s.compare(0, prefix.size(), prefix) == 0; }

void check_description(const codegen::OcpDescription& ocp) {
  check(!ocp.states.empty() && ocp.dynamics.size() == ocp.states.size(), "dynamics do not match the states");
  check(ocp.horizon_N > 0 && ocp.interval_s > 0 && std::isfinite(ocp.interval_s), "horizon");
  check(ocp.integrator_steps > 0, "integrator steps");
  for (const auto* vars : {&ocp.states, &ocp.controls, &ocp.parameters, &ocp.online_data}) {
    for (const codegen::Variable& v : *vars) {
      check(!(v.min > v.max) && !std::isnan(v.min) && !std::isnan(v.max), "bounds of " + v.name);
      check(v.scale > 0 && std::isfinite(v.scale), "scale of " + v.name);
      check(std::isfinite(v.default_value), "default of " + v.name);
    }
  }
  for (const codegen::Constant& c : ocp.constants) check(std::isfinite(c.value), "constant " + c.name);
  for (const auto* term : {&ocp.stage_cost, &ocp.terminal_cost}) {
    check(!term->outputs.empty() && term->weights.size() == term->outputs.size() &&
              term->reference.size() == term->outputs.size(),
          "cost sizes");
    for (double w : term->weights) check(w >= 0 && std::isfinite(w), "cost weight");
    for (double r : term->reference) check(std::isfinite(r), "cost reference");
  }
  check(ocp.estimator.has_value() == (ocp.kind == codegen::ProblemKind::kEstimator), "estimator settings");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string input(reinterpret_cast<const char*>(data), size);
  const std::size_t split = input.find('\0');
  const std::string model = split == std::string::npos ? std::string() : input.substr(0, split);
  const std::string ocp_text = split == std::string::npos ? input : input.substr(split + 1);
  try {
    const codegen::OcpDescription ocp =
        codegen::parse_ocp(ocp_text, kOcpOrigin, [&](const std::string&) { return codegen::ModelSource{model, kModelOrigin}; });
    check_description(ocp);
    const codegen::SymbolicProblem sp = codegen::build_symbolic(ocp);
    std::vector<codegen::GeneratedFile> files = codegen::emit_model(ocp, sp);
    for (auto& f : codegen::emit_solver(ocp, sp)) files.push_back(std::move(f));
    check(!files.empty(), "nothing generated");
    for (const auto& f : files) check(!f.name.empty() && !f.contents.empty(), "empty generated file " + f.name);
  } catch (const codegen::InputError& e) {
    const std::string what = e.what();
    check(starts_with(what, kOcpOrigin) || starts_with(what, kModelOrigin), "InputError without its file: " + what);
  } catch (const std::exception& e) {
    violated(std::string("an exception other than InputError: ") + e.what());
  }
  return 0;
}
