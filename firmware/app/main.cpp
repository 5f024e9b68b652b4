// tricopter-fc: the on-board flight program. The cascade (tricopter::FlightLoop:
// NMHE -> H-NMPC -> allocation -> L-NMPC) in a fixed-period real-time loop,
// fed by one HAL backend:
//   tricopter-fc --sitl 14560            UDP to tricopter-sim --sitl 127.0.0.1:14560
//   tricopter-fc --replay out/square/log.csv   a recorded flight, for benchmarks
//   ... --mcu tcp:127.0.0.1:PORT         split cascade: the L-NMPC on the microcontroller
//                                        (scripts/split_sitl.sh; firmware/README.md)
// Prints a summary at exit: samples, deadline misses, latency, solver failures,
// fallbacks, rejected packets (and --summary-json FILE writes it).
#include <CLI/CLI.hpp>

#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>
#include <string>

#include "app/flight_computer.hpp"
#include "app/flight_log.hpp"
#include "app/realtime.hpp"
#include "hal/replay_source.hpp"
#include "hal/sitl_link.hpp"

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int) { g_stop = true; }

std::string json_stats(const tricopter::sitl::Stats& s) {
  char buf[160];
  std::snprintf(buf, sizeof buf, "{\"median\": %.3f, \"p99\": %.3f, \"max\": %.3f}", s.median, s.p99, s.max);
  return buf;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace tricopter;
  CLI::App app{"tricopter-fc: the tricopter's on-board NMHE/NMPC cascade (flight computer program)"};
  int sitl_port = 0;
  std::string replay_path, log_path, summary_path, scheme = "prepare_then_feedback", pace, mcu_spec;
  double mcu_connect_s = 30.0;
  fc::FlightComputerSettings fcs;
  fc::RealtimeSettings rts;
  FlightLoopSettings loop_settings;
  bool no_realtime = false;
  auto* backend = app.add_option_group("backend", "where measurements come from and commands go");
  backend->add_option("--sitl", sitl_port, "listen on 127.0.0.1:PORT for tricopter-sim --sitl")
      ->check(CLI::Range(1, 65535));
  backend->add_option("--replay", replay_path, "replay the measurements of a tricopter-sim log.csv")
      ->check(CLI::ExistingFile);
  backend->require_option(1);
  // The models are discretised at their interval: the loop runs at exactly that rate.
  using EModel = nmpc_generated::nmhe::Model;
  static_assert(EModel::kIntervalS == nmpc_generated::h_nmpc::Model::kIntervalS &&
                    EModel::kIntervalS == nmpc_generated::l_nmpc::Model::kIntervalS,
                "the three problems must share one sample interval");
  fcs.rate_hz = 1.0 / EModel::kIntervalS;
  app.add_option("--rate", fcs.rate_hz,
                 "loop rate [Hz]; must be the generated models' 1 / kIntervalS (regenerate for another)")
      ->capture_default_str()
      ->check(CLI::Validator(
          [](std::string& v) {
            char* end = nullptr;
            const double hz = std::strtod(v.c_str(), &end);
            return end != v.c_str() && *end == '\0' && std::fabs(hz * EModel::kIntervalS - 1.0) < 1e-9
                       ? std::string()
                       : "the solvers were generated for " + std::to_string(1.0 / EModel::kIntervalS) + " Hz";
          },
          "RATE", "model rate"));
  app.add_option("--pace", pace,
                 "timer: fixed period with absolute deadlines; lockstep: each sample when its measurement "
                 "arrives; freerun: as fast as the source gives samples (default: lockstep for --sitl, "
                 "freerun for --replay)")
      ->check(CLI::IsMember({"timer", "lockstep", "freerun"}));
  app.add_option("--rti-scheme", scheme,
                 "prepare_then_feedback: each solver prepared with this sample's data, then fed back; "
                 "feedback_first: the command out after the feedback phases, the preparations after it "
                 "(lower latency, one-sample-old data; README: Feedback first)")
      ->capture_default_str()
      ->check(CLI::IsMember({"feedback_first", "prepare_then_feedback"}));
  app.add_option("--measurement-wait", fcs.measurement_wait_s,
                 "timer pace: how long after a tick a measurement may arrive [s]")
      ->capture_default_str();
  app.add_option("--lockstep-timeout", fcs.lockstep_timeout_s, "lockstep pace: silence that ends the run [s]")
      ->capture_default_str();
  app.add_option("--missing-limit", fcs.boundary.missing_limit,
                 "missing measurements in a row before the failsafe descent")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--descent-rate", fcs.boundary.descent_rate_m_s, "failsafe descent rate [m/s]")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--rotor-speed-max", loop_settings.rotor_speed_max_rad_s, "rotor speed limit [rad/s]")
      ->capture_default_str();
  app.add_option("--tilt-max", loop_settings.tilt_max_rad, "tilt servo limit [rad]")->capture_default_str();
  app.add_option("--mcu", mcu_spec,
                 "split cascade: the L-NMPC runs on the microcontroller at tcp:HOST:PORT (its UART, served by "
                 "QEMU); this program runs the NMHE, the H-NMPC and the allocation");
  app.add_option("--mcu-timeout", fcs.mcu_timeout_s,
                 "split cascade: the MCU's answer is due within this [s]; none is a lost sample (supervisor)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--mcu-connect-timeout", mcu_connect_s, "split cascade: how long to retry connecting [s]")
      ->capture_default_str();
  app.add_option("--max-samples", fcs.max_samples, "stop after this many samples (0: none)")->capture_default_str();
  app.add_option("--log", log_path, "flight log (CSV), written by a low-priority thread");
  app.add_option("--summary-json", summary_path, "write the exit summary as JSON here");
  app.add_flag("--no-realtime", no_realtime, "no mlockall, SCHED_FIFO or pinning (e.g. under emulation)");
  app.add_option("--cpu", rts.cpu, "pin the loop to this CPU")->check(CLI::NonNegativeNumber);
  app.add_option("--priority", rts.fifo_priority, "SCHED_FIFO priority")->capture_default_str()->check(CLI::Range(1, 99));
  CLI11_PARSE(app, argc, argv);

  parse_rti_scheme(scheme.c_str(), &loop_settings.rti_scheme);
  if (pace.empty()) pace = sitl_port ? "lockstep" : "freerun";
  fcs.pace = pace == "timer" ? fc::Pace::kTimer : pace == "lockstep" ? fc::Pace::kLockstep : fc::Pace::kFreeRun;
  fcs.boundary.sample_s = 1.0 / fcs.rate_hz;

  // Everything that allocates happens here, before the loop.
  fc::SitlLink link;
  fc::ReplaySource replay;
  std::unique_ptr<fc::ReplayCheck> replay_check;
  fc::MeasurementSource* source = nullptr;
  fc::CommandSink* sink = nullptr;
  std::string error;
  if (sitl_port) {
    if (!link.open(static_cast<std::uint16_t>(sitl_port), &error)) {
      std::fprintf(stderr, "tricopter-fc: %s\n", error.c_str());
      return 1;
    }
    source = &link;
    sink = &link;
    std::fprintf(stderr, "tricopter-fc: listening on 127.0.0.1:%d (%s, %s)\n", sitl_port, scheme.c_str(), pace.c_str());
  } else {
    if (!replay.load(replay_path, &error)) {
      std::fprintf(stderr, "tricopter-fc: %s\n", error.c_str());
      return 1;
    }
    replay_check = std::make_unique<fc::ReplayCheck>(replay);
    source = &replay;
    sink = replay_check.get();
  }
  if (const char* why = tricopter::validate(loop_settings)) {
    std::fprintf(stderr, "tricopter-fc: invalid flight-loop settings: %s\n", why);
    return 1;
  }
  fc::FlightLog log;
  if (!log_path.empty() && !log.open(log_path, &error)) {
    std::fprintf(stderr, "tricopter-fc: %s\n", error.c_str());
    return 1;
  }
  static fc::McuLink mcu;
  if (!mcu_spec.empty()) {
    if (!mcu.open(mcu_spec, mcu_connect_s, fcs.stats_capacity, &error)) {
      std::fprintf(stderr, "tricopter-fc: %s\n", error.c_str());
      return 1;
    }
    std::fprintf(stderr, "tricopter-fc: split cascade, the L-NMPC on the MCU at %s\n", mcu_spec.c_str());
  }
  static FlightLoop loop(loop_settings);  // ~1.1 MB of solvers in static storage
  fc::FlightComputer computer(loop, *source, *sink, log.is_open() ? &log : nullptr, fcs,
                              mcu_spec.empty() ? nullptr : &mcu);

  rts.enabled = !no_realtime;
  const fc::RealtimeResult rt = fc::setup_realtime(rts);
  for (const std::string& w : rt.warnings) std::fprintf(stderr, "tricopter-fc: warning: %s\n", w.c_str());
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);

  const fc::Exit why = computer.run(g_stop);

  const sitl::ReportMsg report = computer.report(link.rejected(), link.packets_received());
  if (sitl_port) link.report(report);
  log.close();
  const fc::BoundaryCounts& b = computer.boundary();
  std::printf("tricopter-fc: %s after %llu samples (%s, %s pace, %.0f Hz)\n", fc::to_string(why),
              static_cast<unsigned long long>(report.samples), scheme.c_str(), pace.c_str(), fcs.rate_hz);
  std::printf("  deadline misses       %llu\n", static_cast<unsigned long long>(report.deadline_misses));
  std::printf("  latency [us]          median %.1f  p99 %.1f  max %.1f  (measurement received -> command sent)\n",
              report.latency_us.median, report.latency_us.p99, report.latency_us.max);
  std::printf("  step [us]             median %.1f  p99 %.1f  max %.1f  (feedback + preparation)\n",
              report.step_us.median, report.step_us.p99, report.step_us.max);
  std::printf("  solver failures       %llu\n", static_cast<unsigned long long>(report.solver_failures));
  std::printf("  fallbacks             %llu samples (late %llu, invalid %llu, failsafe entries %llu, idle %llu, "
              "recoveries %llu)\n",
              static_cast<unsigned long long>(report.fallbacks), static_cast<unsigned long long>(b.late),
              static_cast<unsigned long long>(b.invalid), static_cast<unsigned long long>(b.failsafe_entries),
              static_cast<unsigned long long>(b.idle_entries), static_cast<unsigned long long>(b.recoveries));
  if (sitl_port) {
    std::printf("  packets               %llu received, %llu rejected",
                static_cast<unsigned long long>(report.packets_received),
                static_cast<unsigned long long>(report.packets_rejected));
    for (std::size_t i = 0; i < report.rejected_by_reason.size(); ++i) {
      if (report.rejected_by_reason[i]) {
        std::printf(", %s %llu", sitl::to_string(static_cast<sitl::Reject>(i + 1)),
                    static_cast<unsigned long long>(report.rejected_by_reason[i]));
      }
    }
    std::printf(", %llu superseded\n", static_cast<unsigned long long>(link.superseded()));
  }
  const fc::McuLinkCounts& mc = mcu.counts();
  const serial::DeframerCounts& mr = mcu.receive_counts();
  const serial::McuReply& ml = mcu.last_reply();
  const sitl::Stats rtt = nmpc::sample_stats(mcu.round_trip_us());
  const fc::SplitCounts& sc = computer.split();
  if (!mcu_spec.empty()) {
    std::printf("  mcu link (fc)         %llu frames sent, %llu answered, %llu timeouts, %llu crc losses, %llu disconnected, "
                "%llu late, %llu crc rejects, %llu header rejects, %llu bytes skipped\n",
                static_cast<unsigned long long>(mc.sent), static_cast<unsigned long long>(mc.answered),
                static_cast<unsigned long long>(mc.timeouts), static_cast<unsigned long long>(mc.crc_losses),
                static_cast<unsigned long long>(mc.disconnected), static_cast<unsigned long long>(mc.late),
                static_cast<unsigned long long>(mr.crc_rejects), static_cast<unsigned long long>(mr.header_rejects),
                static_cast<unsigned long long>(mr.skipped_bytes));
    std::printf("  mcu link (mcu)        %lu frames received, %lu crc rejects, %lu header rejects, %lu timeouts, "
                "%lu sequence gaps, %llu link-lost frames\n",
                static_cast<unsigned long>(ml.frames_received), static_cast<unsigned long>(ml.crc_rejects),
                static_cast<unsigned long>(ml.header_rejects), static_cast<unsigned long>(ml.timeouts),
                static_cast<unsigned long>(ml.sequence_missed), static_cast<unsigned long long>(mc.mcu_link_lost_frames));
    std::printf("  mcu round trip [us]   median %.1f  p99 %.1f  max %.1f  (input sent -> answer decoded)\n", rtt.median,
                rtt.p99, rtt.max);
    std::printf("  split supervisor      %llu link-lost samples, %llu safe-mode samples, %llu landed samples; "
                "max |mcu command - loop command| %.3g\n",
                static_cast<unsigned long long>(sc.link_lost_samples), static_cast<unsigned long long>(sc.safe_mode_samples),
                static_cast<unsigned long long>(sc.landed_samples), sc.max_command_difference);
  }
  if (replay_check) {
    const auto& d = replay_check->max_difference();
    std::printf("  replay                %llu commands compared; max |command - recorded|: %.3g %.3g %.3g rad/s, %.3g rad\n",
                static_cast<unsigned long long>(replay_check->compared()), d[0], d[1], d[2], d[3]);
  }
  if (log.is_open() || !log_path.empty()) {
    std::printf("  flight log            %llu rows, %llu dropped\n", static_cast<unsigned long long>(log.written()),
                static_cast<unsigned long long>(log.dropped()));
  }
  if (!summary_path.empty()) {
    std::ofstream out(summary_path);
    out << "{\n  \"exit\": \"" << fc::to_string(why) << "\",\n  \"rti_scheme\": \"" << scheme << "\",\n  \"pace\": \""
        << pace << "\",\n  \"samples\": " << report.samples << ",\n  \"deadline_misses\": " << report.deadline_misses
        << ",\n  \"latency_us\": " << json_stats(report.latency_us) << ",\n  \"step_us\": " << json_stats(report.step_us)
        << ",\n  \"solver_failures\": " << report.solver_failures << ",\n  \"fallbacks\": " << report.fallbacks
        << ",\n  \"late\": " << b.late << ",\n  \"invalid\": " << b.invalid << ",\n  \"failsafe_entries\": "
        << b.failsafe_entries << ",\n  \"idle_entries\": " << b.idle_entries << ",\n  \"packets_received\": "
        << report.packets_received << ",\n  \"packets_rejected\": " << report.packets_rejected
        << ",\n  \"send_failures\": " << computer.send_failures();
    if (!mcu_spec.empty()) {
      out << ",\n  \"mcu_link\": {\"sent\": " << mc.sent << ", \"answered\": " << mc.answered << ", \"timeouts\": "
          << mc.timeouts << ", \"crc_losses\": " << mc.crc_losses << ", \"disconnected\": " << mc.disconnected
          << ", \"late\": " << mc.late << ", \"crc_rejects\": " << mr.crc_rejects << ", \"header_rejects\": "
          << mr.header_rejects << ", \"mcu_frames_received\": " << ml.frames_received << ", \"mcu_crc_rejects\": "
          << ml.crc_rejects << ", \"mcu_timeouts\": " << ml.timeouts << ", \"mcu_sequence_missed\": "
          << ml.sequence_missed << ", \"mcu_link_lost_frames\": " << mc.mcu_link_lost_frames
          << ", \"round_trip_us\": " << json_stats(rtt) << ", \"link_lost_samples\": " << sc.link_lost_samples
          << ", \"safe_mode_samples\": " << sc.safe_mode_samples << ", \"landed_samples\": " << sc.landed_samples
          << ", \"max_command_difference\": " << sc.max_command_difference << "}";
    }
    if (replay_check) {
      const auto& d = replay_check->max_difference();
      out << ",\n  \"replay\": {\"compared\": " << replay_check->compared() << ", \"max_command_difference\": [" << d[0]
          << ", " << d[1] << ", " << d[2] << ", " << d[3] << "]}";
    }
    out << "\n}\n";
  }
  return why == fc::Exit::kTimeout ? 3 : 0;
}
