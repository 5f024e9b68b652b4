#include "app/flight_computer.hpp"

#include <cmath>

#include "nmpc/sample_stats.hpp"
#include "protocol/loop_telemetry.hpp"

namespace tricopter::fc {

const char* to_string(Exit e) {
  switch (e) {
    case Exit::kSourceEnded: return "source ended";
    case Exit::kMaxSamples: return "sample limit reached";
    case Exit::kTimeout: return "no measurement within the lock-step timeout";
    case Exit::kStopped: return "stopped by signal";
  }
  return "?";
}

FlightComputer::FlightComputer(FlightLoop& loop, MeasurementSource& source, CommandSink& sink, LogSink* log,
                               const FlightComputerSettings& settings, McuLink* mcu)
    : loop_(loop), source_(source), sink_(sink), log_(log), mcu_(mcu), s_(settings), guard_(settings.boundary) {
  latency_us_.reserve(s_.stats_capacity);
  step_us_.reserve(s_.stats_capacity);
}

void FlightComputer::record(std::vector<double>& v, double x) {
  if (v.size() < v.capacity()) {
    v.push_back(x);  // within the reserved capacity: no allocation
  } else {
    ++stats_dropped_;
  }
}

Exit FlightComputer::run(const std::atomic<bool>& stop) {
  const auto period_ns = static_cast<std::uint64_t>(std::llround(1e9 / s_.rate_hz));
  const auto wait_ns = static_cast<std::uint64_t>(std::llround(s_.measurement_wait_s * 1e9));
  const auto lockstep_ns = static_cast<std::uint64_t>(std::llround(s_.lockstep_timeout_s * 1e9));
  const auto mcu_timeout_ns = static_cast<std::uint64_t>(std::llround(s_.mcu_timeout_s * 1e9));
  std::uint64_t tick = Clock::now_ns() + period_ns;
  std::uint32_t last_sequence = 0;
  double last_latency_us = 0.0;
  TimedMeasurement tm;
  for (;;) {
    if (stop.load(std::memory_order_relaxed)) return Exit::kStopped;
    if (s_.max_samples && samples_ >= s_.max_samples) return Exit::kMaxSamples;
    std::uint64_t deadline = 0;
    if (s_.pace == Pace::kTimer) {
      Clock::sleep_until(tick);
      deadline = tick + wait_ns;
    } else if (s_.pace == Pace::kLockstep) {
      deadline = Clock::now_ns() + lockstep_ns;
    }
    const Receive got = source_.receive(deadline, tm);
    if (got == Receive::kEnd) return Exit::kSourceEnded;
    if (stop.load(std::memory_order_relaxed)) return Exit::kStopped;
    if (got == Receive::kTimeout && s_.pace == Pace::kLockstep) {
      if (Clock::now_ns() < deadline) continue;  // woken early (a signal): wait on
      return Exit::kTimeout;
    }
    const std::uint64_t t0 = Clock::now_ns();
    const bool have = got == Receive::kMeasurement;
    if (have) last_sequence = tm.sequence;

    FlightLoop::PositionPreview setpoints = have ? tm.setpoints_m : setpoints_m_;
    const Measurement* use = nullptr;
    const sitl::Mode mode = guard_.update(have ? &tm.z : nullptr, loop_.output(), setpoints, &use);
    if (use != nullptr) {
      setpoints_m_ = tm.setpoints_m;  // the mission as last validly heard of
    } else {
      // Without a valid sample the held set-points move on by one node (the last held).
      for (std::size_t k = 0; k + 1 < setpoints_m_.size(); ++k) setpoints_m_[k] = setpoints_m_[k + 1];
      if (mode != sitl::Mode::kFailsafeDescent) setpoints = setpoints_m_;
    }
    if (guard_.restart_from_ground()) loop_.reset();
    sitl::CommandMsg c;
    if (mode == sitl::Mode::kIdle) {
      sitl::pack(loop_.output(), c);
      c.command = {0.0, 0.0, 0.0, 0.0};  // motors idle, tilt centred
      c.measurement_missing = use == nullptr ? 1 : 0;
    } else {
      const SetpointOrigin origin =
          mode == sitl::Mode::kFailsafeDescent ? SetpointOrigin::kFailsafe : SetpointOrigin::kMission;
      const LoopOutput* split_out = nullptr;
      bool mcu_answered = false;
      serial::McuReply reply;
      if (mcu_ != nullptr) {
        const LowLevelInput* in = loop_.feedback_to_low_level(use, setpoints, origin);
        if (in == nullptr) {
          split_out = &loop_.output();
        } else {
          mcu_answered = mcu_->exchange(*in, Clock::now_ns() + mcu_timeout_ns, reply);
          split_out = &loop_.feedback_from_low_level(mcu_answered ? &reply.low : nullptr);
        }
      }
      const LoopOutput& out = split_out != nullptr ? *split_out : loop_.feedback(use, setpoints, origin);
      sitl::pack(out, c);
      if (mcu_ != nullptr) {
        if (mcu_answered) {
          // The MCU drives the actuators: its command, which it computed from
          // the same shares with the same function as the loop.
          for (int i = 0; i < 4; ++i) {
            split_.max_command_difference = std::fmax(split_.max_command_difference, std::fabs(reply.command[i] - out.command[i]));
          }
          c.command = reply.command;
        }
        if (out.health & kHealthLowLinkLost) ++split_.link_lost_samples;
        if (out.mode == FlightMode::kSafeHold || out.mode == FlightMode::kSafeDescent) ++split_.safe_mode_samples;
        if (out.mode == FlightMode::kNormal) flew_ = true;
        if (out.mode == FlightMode::kOnGround && flew_) ++split_.landed_samples;
      }
      if (!nmpc::usable(out.h_nmpc_status) || !nmpc::usable(out.l_nmpc_status) ||
          (!out.measurement_missing && !nmpc::usable(out.nmhe_status))) {
        ++solver_failures_;
      }
    }
    c.mode = mode;
    c.measurement_sequence = last_sequence;
    c.previous_latency_us = last_latency_us;
    if (!sink_.send(c)) ++send_failures_;
    const std::uint64_t sent = Clock::now_ns();
    double feedback_us = 1e-3 * static_cast<double>(sent - t0), prepare_us = 0.0;
    if (mode != sitl::Mode::kIdle) {
      loop_.prepare();
      prepare_us = 1e-3 * static_cast<double>(Clock::now_ns() - sent);
    }
    const std::uint64_t done = Clock::now_ns();
    if (have) {
      last_latency_us = 1e-3 * static_cast<double>(sent - tm.received_ns);
      record(latency_us_, last_latency_us);
    }
    record(step_us_, 1e-3 * static_cast<double>(done - t0));
    ++samples_;

    if (s_.pace == Pace::kTimer) {
      tick += period_ns;
      if (done > tick) {  // the next tick has passed: count it and every other one missed
        const std::uint64_t missed = (done - tick) / period_ns + 1;
        deadline_misses_ += missed;
        tick += missed * period_ns;
        loop_.skip(static_cast<int>(missed));  // the estimate bridges the samples that went by
      }
    } else if (done - t0 > period_ns) {
      ++deadline_misses_;
    }
    if (log_) {
      LogRecord r;
      r.stamp_ns = have ? tm.stamp_ns : 0;
      r.received_ns = have ? tm.received_ns : 0;
      r.sequence = last_sequence;
      r.latency_us = have ? last_latency_us : 0.0;
      r.feedback_us = feedback_us;
      r.prepare_us = prepare_us;
      r.command = c;
      r.deadline_misses = deadline_misses_;
      log_->push(r);
    }
  }
}

sitl::ReportMsg FlightComputer::report(const sitl::RejectCounts& rejected, std::uint64_t packets_received) const {
  sitl::ReportMsg r;
  const BoundaryCounts& b = guard_.counts();
  r.samples = samples_;
  r.deadline_misses = deadline_misses_;
  r.missing_measurements = b.late + b.invalid;
  r.failsafe_entries = b.failsafe_entries;
  r.solver_failures = solver_failures_;
  r.fallbacks = b.fallback_samples;
  r.packets_received = packets_received;
  r.packets_rejected = rejected.total();
  r.rejected_by_reason = rejected.by_reason;
  r.latency_us = nmpc::sample_stats(latency_us_);
  r.step_us = nmpc::sample_stats(step_us_);
  r.rti_scheme = static_cast<std::uint64_t>(loop_.settings().rti_scheme);
  return r;
}

}  // namespace tricopter::fc
