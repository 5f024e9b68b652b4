// fc-probe: memory figures of the flight loop (tricopter::FlightLoop) as
// compiled for the target it runs on, for scripts/firmware-report.sh. Built in
// the host and in the cross build; run under qemu-aarch64 for the aarch64 one.
//
//   fc-probe                         the objects' sizes only
//   fc-probe --replay LOG [--samples N] [--rti-scheme S]
//       also the peak stack of the flight loop's feedback() + prepare() over
//       the first N samples of a tricopter-sim log.csv (0: all), by stack
//       painting (bench/stack_meter.hpp)
//   fc-probe --replay LOG [--samples N] [--rti-scheme S] --callgrind
//       under valgrind --tool=callgrind --instr-atstart=no --collect-atstart=no:
//       instead of the stack, counts the flight loop's calls only. Collection is
//       switched on around each feedback() and each prepare() and the counts are
//       dumped after each of them (two dumps per sample, "feedback K" and
//       "prepare K"), so each dump's totals are one call's instructions.
//
// Prints one JSON object on stdout. The samples are read and copied before the
// measured part starts: only the FlightLoop calls run on the painted stack or
// are counted.
#include "hal/hal.hpp"
#include "hal/replay_source.hpp"
#include "stack_meter.hpp"
#include "tricopter/flight_loop.hpp"
#include "tricopter/rti_scheme.hpp"

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#if defined(__has_include)
#if __has_include(<valgrind/callgrind.h>)
#include <valgrind/callgrind.h>
#define FC_PROBE_HAVE_CALLGRIND 1
#endif
#endif
#ifndef FC_PROBE_HAVE_CALLGRIND
#define FC_PROBE_HAVE_CALLGRIND 0
#endif

namespace {

using tricopter::FlightLoop;

const char* target_name() {
#if defined(__aarch64__)
  return "aarch64";
#elif defined(__x86_64__)
  return "x86_64";
#else
  return "unknown";
#endif
}

int usage(const char* why) {
  std::fprintf(stderr,
               "fc-probe: %s\nusage: fc-probe [--replay LOG.csv [--samples N] [--rti-scheme "
               "feedback_first|prepare_then_feedback] [--callgrind]]\n",
               why);
  return 2;
}

struct Run {
  std::size_t samples = 0;
  long liftoff_sample = -1;  // first sample with the estimator running (-1: none)
  std::size_t estimator_samples = 0;
  std::size_t solver_failures = 0;
};

// One sample through the flight loop, as tricopter-fc runs it (no boundary guard:
// the replay has no gaps).
void account(const tricopter::LoopOutput& out, std::size_t k, Run& run) {
  if (out.estimator_running) {
    if (run.liftoff_sample < 0) run.liftoff_sample = static_cast<long>(k);
    ++run.estimator_samples;
  }
  if (!nmpc::usable(out.h_nmpc_status) || !nmpc::usable(out.l_nmpc_status) ||
      (out.estimator_running && !nmpc::usable(out.nmhe_status))) {
    ++run.solver_failures;
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::string replay_path;
  long samples_wanted = 0;
  bool callgrind = false;
  tricopter::FlightLoopSettings settings;
  settings.rti_scheme = tricopter::RtiScheme::kFeedbackFirst;
  for (int i = 1; i < argc; ++i) {
    const bool has_value = i + 1 < argc;
    if (std::strcmp(argv[i], "--replay") == 0 && has_value) {
      replay_path = argv[++i];
    } else if (std::strcmp(argv[i], "--samples") == 0 && has_value) {
      char* end = nullptr;
      samples_wanted = std::strtol(argv[++i], &end, 10);
      if (*end != '\0' || samples_wanted < 0) return usage("--samples wants a count >= 0");
    } else if (std::strcmp(argv[i], "--rti-scheme") == 0 && has_value) {
      if (!tricopter::parse_rti_scheme(argv[++i], &settings.rti_scheme)) return usage("unknown --rti-scheme");
    } else if (std::strcmp(argv[i], "--callgrind") == 0) {
      callgrind = true;
    } else {
      return usage((std::string("unknown or incomplete argument ") + argv[i]).c_str());
    }
  }
  if (callgrind && replay_path.empty()) return usage("--callgrind needs --replay");
  if (callgrind && !FC_PROBE_HAVE_CALLGRIND) {
    std::fprintf(stderr, "fc-probe: built without <valgrind/callgrind.h>: no --callgrind\n");
    return 1;
  }

  std::printf("{\n  \"target\": \"%s\",\n  \"compiler\": \"g++ %s\",\n", target_name(), __VERSION__);
  std::printf("  \"object_bytes\": {\"estimator\": %zu, \"high_solver\": %zu, \"low_solver\": %zu, "
              "\"flight_loop\": %zu}",
              sizeof(FlightLoop::Estimator), sizeof(FlightLoop::HighSolver), sizeof(FlightLoop::LowSolver),
              sizeof(FlightLoop));
  if (replay_path.empty()) {
    std::printf("\n}\n");
    return 0;
  }

  // Everything that allocates or reads files, before the measured part.
  tricopter::fc::ReplaySource source;
  std::string error;
  if (!source.load(replay_path, &error)) {
    std::fprintf(stderr, "fc-probe: %s\n", error.c_str());
    return 1;
  }
  const std::size_t n = samples_wanted > 0 ? std::min(source.rows(), static_cast<std::size_t>(samples_wanted))
                                           : source.rows();
  std::vector<tricopter::fc::TimedMeasurement> in(n);
  for (std::size_t k = 0; k < n; ++k) {
    if (source.receive(0, in[k]) != tricopter::fc::Receive::kMeasurement) {
      std::fprintf(stderr, "fc-probe: %s: fewer rows than counted\n", replay_path.c_str());
      return 1;
    }
  }
  static FlightLoop loop(settings);  // ~1 MB of solvers: static storage, off the measured stack
  Run run;
  run.samples = n;
  std::printf(",\n  \"replay\": {\"log\": \"%s\", \"rows\": %zu, \"samples\": %zu, \"rti_scheme\": \"%s\"}",
              replay_path.c_str(), source.rows(), n, tricopter::to_string(settings.rti_scheme));

  if (callgrind) {
#if FC_PROBE_HAVE_CALLGRIND
    char label[48];
    CALLGRIND_START_INSTRUMENTATION;
    for (std::size_t k = 0; k < n; ++k) {
      CALLGRIND_TOGGLE_COLLECT;
      const tricopter::LoopOutput& out = loop.feedback(&in[k].z, in[k].setpoints_m);
      CALLGRIND_TOGGLE_COLLECT;
      std::snprintf(label, sizeof label, "feedback %zu", k);
      CALLGRIND_DUMP_STATS_AT(label);
      CALLGRIND_TOGGLE_COLLECT;
      loop.prepare();
      CALLGRIND_TOGGLE_COLLECT;
      std::snprintf(label, sizeof label, "prepare %zu", k);
      CALLGRIND_DUMP_STATS_AT(label);
      account(out, k, run);
    }
    CALLGRIND_STOP_INSTRUMENTATION;
    std::printf(",\n  \"callgrind\": {\"dumps\": %zu, \"running_on_valgrind\": %u}", 2 * n,
                static_cast<unsigned>(RUNNING_ON_VALGRIND));
#endif
  } else {
    const std::size_t base = nmpc::bench::thread_baseline_stack();
    const std::size_t used = nmpc::bench::peak_stack_bytes([&] {
      for (std::size_t k = 0; k < n; ++k) {
        loop.feedback(&in[k].z, in[k].setpoints_m);
        loop.prepare();
        account(loop.output(), k, run);
      }
    });
    std::printf(",\n  \"stack\": {\"peak_bytes\": %zu, \"measured_bytes\": %zu, \"thread_baseline_bytes\": %zu}",
                used > base ? used - base : 0, used, base);
  }
  std::printf(",\n  \"flight\": {\"liftoff_sample\": %ld, \"estimator_samples\": %zu, \"solver_failures\": %zu}\n}\n",
              run.liftoff_sample, run.estimator_samples, run.solver_failures);
  return 0;
}
