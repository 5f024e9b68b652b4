// nmpc-codegen: turns an OCP file (config/*.yaml) into the C++ model sources of
// one problem. Usage: nmpc-codegen OCP.yaml -o OUTDIR [--name NAME] [--scalar double|float]
// Exit status: 0 written (or checked), 1 the input is refused, 2 usage, 3 a bug,
// 4 the output folder cannot be written (the earlier output is left as it was).
#include "emit.hpp"
#include "ocp_file.hpp"
#include "output_set.hpp"
#include "symbolic.hpp"

#include <CLI/CLI.hpp>

#include <iostream>

int main(int argc, char** argv) {
  CLI::App app{"nmpc-codegen: generate fixed-size NMPC/NMHE model code from an OCP file"};
  std::string ocp_path, out_dir, name, scalar;
  bool check_only = false;
  app.add_option("ocp", ocp_path, "OCP file (YAML), e.g. config/h_nmpc.yaml")->required();
  app.add_option("-o,--output", out_dir, "output folder (created if missing)");
  app.add_option("--name", name, "generate the problem under this name instead of the file's `name`");
  app.add_option("--scalar", scalar, "double or float, instead of the file's `scalar` (default double)");
  app.add_flag("--check", check_only, "validate the OCP file and generate in memory, write nothing");
  CLI11_PARSE(app, argc, argv);
  if (out_dir.empty() && !check_only) {
    std::cerr << "nmpc-codegen: an output folder (-o) is required unless --check is given\n";
    return 2;
  }
  try {
    codegen::OcpDescription ocp = codegen::read_ocp_file(ocp_path);
    codegen::override_name_and_scalar(ocp, name, scalar);
    const codegen::SymbolicProblem sp = codegen::build_symbolic(ocp);
    std::vector<codegen::GeneratedFile> files = codegen::emit_model(ocp, sp);
    for (auto& f : codegen::emit_solver(ocp, sp)) files.push_back(std::move(f));
    if (!check_only) codegen::write_output_set(out_dir, files);
    std::cout << "nmpc-codegen: " << ocp.name << " (nx=" << ocp.states.size()
              << ", nu=" << ocp.controls.size() << ", np=" << ocp.parameters.size()
              << ", nod=" << ocp.online_data.size() << ", N=" << ocp.horizon_N << "): "
              << (check_only ? "ok, nothing written" : "wrote");
    if (!check_only) {
      for (const auto& f : files) std::cout << " " << out_dir << "/" << f.name;
    }
    std::cout << "\n";
    return 0;
  } catch (const codegen::InputError& e) {
    std::cerr << "nmpc-codegen: error: " << e.what() << "\n";
    return 1;
  } catch (const codegen::OutputError& e) {
    std::cerr << "nmpc-codegen: error: " << e.what() << "\n";
    return 4;
  } catch (const std::exception& e) {
    std::cerr << "nmpc-codegen: internal error: " << e.what() << "\n";
    return 3;
  }
}
