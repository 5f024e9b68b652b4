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
#pragma once

#include <atomic>
#include <cstdint>
#include <vector>

#include "app/boundary_guard.hpp"
#include "hal/hal.hpp"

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
};

enum class Exit { kSourceEnded, kMaxSamples, kTimeout, kStopped };
const char* to_string(Exit e);

class FlightComputer {
 public:
  // Allocates the statistics buffers here, never in run().
  FlightComputer(FlightLoop& loop, MeasurementSource& source, CommandSink& sink, LogSink* log,
                 const FlightComputerSettings& settings);

  // The loop; returns why it stopped. `stop` is polled once per sample (SIGINT).
  Exit run(const std::atomic<bool>& stop);

  // The run's figures (samples, misses, latency and step-time statistics, ...).
  // rejected: the backend's packet counts, merged in by the caller.
  sitl::ReportMsg report(const sitl::RejectCounts& rejected, std::uint64_t packets_received) const;
  const BoundaryCounts& boundary() const { return guard_.counts(); }
  std::uint64_t send_failures() const { return send_failures_; }
  std::uint64_t latency_samples_dropped() const { return stats_dropped_; }

 private:
  void record(std::vector<double>& v, double x);

  FlightLoop& loop_;
  MeasurementSource& source_;
  CommandSink& sink_;
  LogSink* log_;
  FlightComputerSettings s_;
  BoundaryGuard guard_;
  FlightLoop::PositionPreview setpoints_m_{};
  std::vector<double> latency_us_, step_us_;
  std::uint64_t samples_ = 0, deadline_misses_ = 0, solver_failures_ = 0, send_failures_ = 0, stats_dropped_ = 0;
};

}  // namespace tricopter::fc
