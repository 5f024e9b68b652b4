// The flight computer's hardware abstraction: the four things the flight
// program needs from the world, as small interfaces with explicit data.
//
//   MeasurementSource  one sample's measurement (state, applied input) and
//                      the mission's set-points, stamped when it arrived
//   CommandSink        the actuator command and the loop's telemetry
//   Clock              CLOCK_MONOTONIC and absolute sleeps
//   LogSink            one record per sample (app/flight_log.hpp: a fixed-memory
//                      ring drained by a low-priority thread into a CSV file)
//
// Backends: `sitl` (hal/sitl_link.hpp: UDP to tricopter-sim) and `replay`
// (hal/replay_source.hpp: a recorded log.csv). On a vehicle the measurement
// source is the state estimate input (IMU, motion capture or GNSS/INS driver
// into a Measurement, plus the rotor speeds read back from the ESCs' telemetry
// and the tilt servo's position) and the command sink the ESC (DShot/PWM) and
// servo output: each is one class implementing the interface below, chosen in
// main.cpp; nothing above this header changes.
//
// Every call on the real-time path is allocation-free and does not block past
// the deadline it is given.
#pragma once

#include <cstdint>

#include "protocol/sitl_protocol.hpp"
#include "tricopter/flight_loop.hpp"

namespace tricopter::fc {

// One sample as it arrived at the flight computer.
struct TimedMeasurement {
  Measurement z;                      // SI, the FlightLoop's order
  FlightLoop::PositionPreview setpoints_m{};
  std::uint64_t received_ns = 0;      // CLOCK_MONOTONIC when it was taken in
  std::uint64_t stamp_ns = 0;         // the sender's sample time
  std::uint32_t sequence = 0;
};

enum class Receive {
  kMeasurement,  // `out` holds a new sample
  kTimeout,      // none arrived before the deadline
  kEnd,          // the source is finished (replay at its end, simulator said so)
};

class MeasurementSource {
 public:
  virtual ~MeasurementSource() = default;
  // Waits until a new sample arrives or CLOCK_MONOTONIC reaches deadline_ns.
  // If several arrived since the last call the newest is returned and the
  // older ones are counted as stale by the backend.
  virtual Receive receive(std::uint64_t deadline_ns, TimedMeasurement& out) = 0;
};

class CommandSink {
 public:
  virtual ~CommandSink() = default;
  // Sends the actuator command (command.command) answering the measurement
  // command.measurement_sequence; the rest is the loop's telemetry for the
  // ground side. Returns false if it could not be handed on (counted by the caller).
  virtual bool send(const sitl::CommandMsg& command) = 0;
  // The end of the run: the program's figures, for a backend that reports them.
  virtual void report(const sitl::ReportMsg&) {}
};

// One sample of the flight log.
struct LogRecord {
  std::uint64_t stamp_ns = 0;       // the measurement's sample time
  std::uint64_t received_ns = 0;    // CLOCK_MONOTONIC when it arrived (0: none)
  std::uint32_t sequence = 0;
  double latency_us = 0.0;          // received -> command sent
  double feedback_us = 0.0, prepare_us = 0.0;  // the flight loop's two phases
  sitl::CommandMsg command;         // what was sent, with the loop's telemetry
  std::uint64_t deadline_misses = 0;
};

class LogSink {
 public:
  virtual ~LogSink() = default;
  // Never blocks and never allocates: a sink that cannot keep up drops and counts.
  virtual void push(const LogRecord& record) = 0;
};

class Clock {
 public:
  static std::uint64_t now_ns();
  // clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME) until t_ns, resumed after signals.
  static void sleep_until(std::uint64_t t_ns);
};

}  // namespace tricopter::fc
