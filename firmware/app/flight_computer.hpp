// The on-board program's loop: measurements from a MeasurementSource, through
// the BoundaryGuard into tricopter::FlightLoop, commands to a CommandSink, a
// record per sample into the FlightLog. The same FlightLoop as the simulator's.
//
// Pacing (FlightComputerSettings::pace):
//   kTimer     a fixed period with absolute deadlines (clock_nanosleep,
//              TIMER_ABSTIME): at each tick the newest measurement that has
//              arrived, or that arrives within `measurement_wait_s`, is used;
//              none is a late measurement. A tick whose work ends after the next
//              tick is a deadline miss; the missed ticks are skipped.
//   kLockstep  each sample when its measurement arrives (SITL against a
//              lock-stepped simulator); no measurement for `lockstep_timeout_s`
//              ends the run. Work longer than a period counts as a miss.
//   kFreeRun   as fast as the source gives samples (replay benchmarks).
//
// Per sample, with FlightLoop's kFeedbackFirst scheme: feedback -> command out
// -> prepare; the latency is measurement received -> command sent.
//
// Split cascade (an McuLink given): the loop runs to the L-NMPC's input
// (FlightLoop::feedback_to_low_level), the microcontroller's L-NMPC answers
// over the link within `mcu_timeout_s`, the loop completes the sample with
// its answer (or, without one, with its own L-NMPC and the supervisor told:
// feedback_from_low_level(nullptr)), and the command sent on is the MCU's,
// which drives the actuators.
#pragma once

#include <atomic>
#include <cstdint>
#include <vector>

#include "app/boundary_guard.hpp"
#include "hal/hal.hpp"
#include "hal/mcu_link.hpp"

namespace tricopter::fc {

enum class Pace { kTimer, kLockstep, kFreeRun };

struct FlightComputerSettings {
  double rate_hz = 100.0;
  Pace pace = Pace::kTimer;
  double measurement_wait_s = 0.005;  // kTimer: how long after a tick a measurement may still come
  double lockstep_timeout_s = 30.0;   // kLockstep: silence that ends the run
  std::uint64_t max_samples = 0;      // 0: until the source ends
  std::size_t stats_capacity = 360000;  // samples whose latency is kept for the summary (1 h at 100 Hz)
  BoundarySettings boundary;
  double mcu_timeout_s = 0.05;        // split cascade: the MCU's answer is due within this [s]
};

// The split cascade's figures (FlightComputer with an McuLink).
struct SplitCounts {
  std::uint64_t link_lost_samples = 0;  // samples the loop's own L-NMPC flew (kHealthLowLinkLost)
  std::uint64_t safe_mode_samples = 0;  // samples in kSafeHold / kSafeDescent
  std::uint64_t landed_samples = 0;     // samples on the ground after having flown
  double max_command_difference = 0.0;  // max |MCU's command - the loop's| over the answered samples
};

enum class Exit { kSourceEnded, kMaxSamples, kTimeout, kStopped };
const char* to_string(Exit e);

class FlightComputer {
 public:
  // Allocates the statistics buffers here, never in run().
  // mcu: the split cascade's link (nullptr: the whole cascade here).
  FlightComputer(FlightLoop& loop, MeasurementSource& source, CommandSink& sink, LogSink* log,
                 const FlightComputerSettings& settings, McuLink* mcu = nullptr);

  // The loop; returns why it stopped. `stop` is polled once per sample (SIGINT).
  Exit run(const std::atomic<bool>& stop);

  // The run's figures (samples, misses, latency and step-time statistics, ...).
  // rejected: the backend's packet counts, merged in by the caller.
  sitl::ReportMsg report(const sitl::RejectCounts& rejected, std::uint64_t packets_received) const;
  const BoundaryCounts& boundary() const { return guard_.counts(); }
  std::uint64_t send_failures() const { return send_failures_; }
  std::uint64_t latency_samples_dropped() const { return stats_dropped_; }
  const SplitCounts& split() const { return split_; }

 private:
  void record(std::vector<double>& v, double x);

  FlightLoop& loop_;
  MeasurementSource& source_;
  CommandSink& sink_;
  LogSink* log_;
  McuLink* mcu_;
  SplitCounts split_;
  bool flew_ = false;
  FlightComputerSettings s_;
  BoundaryGuard guard_;
  FlightLoop::PositionPreview setpoints_m_{};
  std::vector<double> latency_us_, step_us_;
  std::uint64_t samples_ = 0, deadline_misses_ = 0, solver_failures_ = 0, send_failures_ = 0, stats_dropped_ = 0;
};

}  // namespace tricopter::fc
