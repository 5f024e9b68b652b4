// tricopter-sim: flies a scenario (config/square.yaml) with the learning-based
// cascade against the CVODE plant and reports how well it did.
//   tricopter-sim --scenario config/square.yaml --out DIR [--no-plots] [--quiet]
//                 [--rti-scheme feedback_first] [--sitl HOST:PORT [--sitl-realtime] [--sitl-timeout S]]
// Writes DIR/log.csv, DIR/summary.json and, through sim/plot_results.py, PNG plots.
// Exit status: 0 the scenario's acceptance passed, 1 an error, 2 plotting failed,
// 3 the acceptance failed (each failed criterion printed), 130 stopped by SIGINT
// (the summary of the samples so far is marked "partial": true; no plots).
#include "sim/scenario.hpp"
#include "sim/scenario_runner.hpp"

#include <CLI/CLI.hpp>

#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>

namespace {

volatile std::sig_atomic_t g_stop = 0;
extern "C" void on_sigint(int) { g_stop = 1; }

void print_summary(const nmpc::sim::RunSummary& r) {
  std::printf("\n%-34s %10s %10s %10s\n", "", "x / phi", "y / theta", "z / psi");
  std::printf("%-34s %10.4f %10.4f %10.4f\n", "position RMSE [m]", r.rmse_position_m[0], r.rmse_position_m[1],
              r.rmse_position_m[2]);
  std::printf("%-34s %10.4f %10.4f %10.4f\n", "  paper", 0.3494, 0.3071, 0.2848);
  std::printf("%-34s %10.3f %10.3f %10.3f\n", "attitude RMSE (L-NMPC) [deg]", r.rmse_attitude_deg[0],
              r.rmse_attitude_deg[1], r.rmse_attitude_deg[2]);
  std::printf("%-34s %10.3f %10.3f %10.3f\n", "  paper", 3.92, 5.74, 2.32);
  std::printf("\n%-34s %10.4f\n", "K_F error > 2 s after a change", r.KF_error_after_settle);
  std::printf("%-34s %10.4f\n", "K_tau error > 2 s after a change", r.Ktau_error_after_settle);
  std::printf("%-34s %10d\n", "bound violations", r.bound_violations);
  std::printf("%-34s %10d\n", "solver failures", r.solver_failures);
  std::printf("%-34s %10d\n", "QP iteration limits (usable)", r.qp_max_iterations);
  std::printf("%-34s %10.2f\n", "lift-off [s]", r.liftoff_time_s);
  std::printf("\n%-34s %10s %10s %10s\n", "time per sample [us]", "median", "p99", "max");
  const std::pair<const char*, const nmpc::sim::TimingStats*> rows[] = {
      {"NMHE", &r.nmhe_us}, {"H-NMPC", &r.h_nmpc_us}, {"L-NMPC", &r.l_nmpc_us}, {"whole loop", &r.loop_us}};
  for (const auto& [name, t] : rows) std::printf("%-34s %10.1f %10.1f %10.1f\n", name, t->median, t->p99, t->max);
  if (r.measurements_missing) std::printf("%-34s %10d\n", "samples without a measurement", r.measurements_missing);
  std::printf("\n%-34s %10.3f\n", "min altitude after lift-off [m]", r.min_altitude_after_liftoff_m);
  std::printf("%-34s %10.3f\n", "max tilt |phi|, |theta| [rad]", r.max_tilt_rad);
  std::printf("%-34s %10d\n", "ground contacts after lift-off", r.ground_contacts_after_liftoff);
  std::printf("%-34s %10d\n", "samples with saturated actuators", r.actuator_saturated_samples);
  std::printf("%-34s %10d\n", "non-finite samples", r.nonfinite_samples);
  std::printf("%-34s %10d\n", "safe-mode entries", r.safe_mode_entries);
  if (r.recovery_s >= 0) std::printf("%-34s %10.2f\n", "recovery [s]", r.recovery_s);
  for (int b = 0; b < tricopter::kHealthBitCount; ++b) {
    if (r.health_samples[b]) std::printf("  health %-27s %10d samples\n", tricopter::health_bit_name(b), r.health_samples[b]);
  }
  if (r.sitl) {
    std::printf("(SITL: times as the firmware reports them with each command, i.e. up to the command; its whole\n"
                " step, preparation included, is the firmware's step_us in summary.json)\n");
    const nmpc::sim::SitlFigures& f = *r.sitl;
    std::printf("\nSITL link: %llu packets sent, %llu received, %llu rejected, %llu command timeouts\n",
                static_cast<unsigned long long>(f.packets_sent), static_cast<unsigned long long>(f.packets_received),
                static_cast<unsigned long long>(f.packets_rejected), static_cast<unsigned long long>(f.command_timeouts));
    if (f.have_report) {
      const auto& w = f.firmware;
      std::printf("firmware: %llu samples, latency [us] median %.1f p99 %.1f max %.1f, %llu deadline misses, "
                  "%llu fallbacks, %llu packets rejected\n",
                  static_cast<unsigned long long>(w.samples), w.latency_us.median, w.latency_us.p99, w.latency_us.max,
                  static_cast<unsigned long long>(w.deadline_misses), static_cast<unsigned long long>(w.fallbacks),
                  static_cast<unsigned long long>(w.packets_rejected));
    } else {
      std::printf("firmware: no report received\n");
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"tricopter-sim: the learning-based NMHE/NMPC cascade against a SUNDIALS plant"};
  std::string scenario_path = "config/square.yaml", out_dir = "out/square";
  bool no_plots = false, quiet = false;
  app.add_option("--scenario", scenario_path, "scenario file")->capture_default_str();
  app.add_option("--out", out_dir, "output folder for log.csv, summary.json and plots")->capture_default_str();
  app.add_flag("--no-plots", no_plots, "do not draw the PNG plots");
  app.add_flag("--quiet", quiet, "no progress line");
  std::string rti_scheme;
  app.add_option("--rti-scheme", rti_scheme, "override the scenario's rti_scheme (prepare_then_feedback, feedback_first)")
      ->check(CLI::IsMember({"prepare_then_feedback", "feedback_first"}));
  double command_delay_us = -1.0;
  app.add_option("--command-delay-us", command_delay_us,
                 "override the scenario's command_delay_s: the plant keeps the last command this long per sample [us]")
      ->check(CLI::NonNegativeNumber);
  nmpc::sim::RunOptions options;
  app.add_option("--sitl", options.sitl_address,
                 "fly against tricopter-fc --sitl at HOST:PORT (e.g. 127.0.0.1:14560) instead of in-process");
  app.add_flag("--sitl-realtime", options.sitl_realtime, "SITL paced by the wall clock instead of lock-step");
  app.add_option("--sitl-timeout", options.sitl_timeout_s, "seconds without a command before the run is ended")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--record-l-nmpc", options.l_nmpc_record_path,
                 "write the L-NMPC's inputs and controls of every sample to this CSV (firmware/mcu/)");
  CLI11_PARSE(app, argc, argv);
  try {
    nmpc::sim::Scenario scenario = nmpc::sim::load_scenario(scenario_path);
    if (!rti_scheme.empty()) tricopter::parse_rti_scheme(rti_scheme.c_str(), &scenario.rti_scheme);
    if (command_delay_us >= 0.0) {
      if (command_delay_us * 1e-6 >= scenario.sample_s) throw std::runtime_error("--command-delay-us must be below the sample time");
      scenario.command_delay_s = command_delay_us * 1e-6;
    }
    options.out_dir = out_dir;
    options.progress = !quiet;
    options.stop_requested = &g_stop;
    std::signal(SIGINT, on_sigint);
    const nmpc::sim::RunSummary r = nmpc::sim::run_scenario(scenario, options);
    print_summary(r);
    std::printf("\nresults: %s/summary.json, %s/log.csv\n", out_dir.c_str(), out_dir.c_str());
    if (r.partial) {
      std::fprintf(stderr, "tricopter-sim: interrupted after %d samples (partial summary)\n", r.samples);
      return 130;
    }
    for (const std::string& f : r.failures) std::fprintf(stderr, "tricopter-sim: acceptance failed: %s\n", f.c_str());
    if (!no_plots) {
      const std::string cmd = std::string(NMPC_PYTHON3) + " " + NMPC_PLOT_SCRIPT + " '" + out_dir + "'";
      if (std::system(cmd.c_str()) != 0) {
        std::fprintf(stderr, "tricopter-sim: plotting failed (%s)\n", cmd.c_str());
        return 2;
      }
    }
    return r.passed ? 0 : 3;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "tricopter-sim: error: %s\n", e.what());
    return 1;
  }
}
