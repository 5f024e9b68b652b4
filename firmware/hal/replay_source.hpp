// `replay` backend: the measurements of a recorded tricopter-sim log.csv, one
// row per sample, for benchmarks on the target and for checking a target
// build against the host's recorded commands.
//
// The log's measurement columns (x_meas .. r_meas, Om1_meas .. mu_meas, written
// at full precision) are what the recorded flight loop was given; the set-point
// preview of row k is the x_ref, y_ref, z_ref of rows k .. k + N (the last row
// repeated past the end). The whole file is read at construction (before the
// loop); receive() then only copies.
//
// ReplayCheck is the matching command sink: it compares each command with the
// one recorded in the same row (Om1, Om2, Om3, mu) and keeps the largest
// difference, so a replay on another target says how far its controls are from
// the host's on exactly the same inputs.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "hal/hal.hpp"

namespace tricopter::fc {

class ReplaySource final : public MeasurementSource {
 public:
  // Reads `path`; false with a message naming the file (and the column or line) on failure.
  bool load(const std::string& path, std::string* error);

  // The next row, at once (the pace is the caller's timer); kEnd after the last.
  Receive receive(std::uint64_t deadline_ns, TimedMeasurement& out) override;

  std::size_t rows() const { return measurements_.size(); }
  // The recorded command of row k (Om1..3 [rad/s], mu [rad]).
  const std::array<double, 4>& recorded_command(std::size_t k) const { return commands_[k]; }
  std::size_t next_row() const { return next_; }

 private:
  std::vector<Measurement> measurements_;
  std::vector<std::array<double, 3>> setpoints_m_;
  std::vector<std::array<double, 4>> commands_;
  std::vector<double> t_s_;
  std::size_t next_ = 0;
};

class ReplayCheck final : public CommandSink {
 public:
  explicit ReplayCheck(const ReplaySource& source) : source_(source) {}
  bool send(const sitl::CommandMsg& command) override;
  // Largest |command - recorded| per channel so far.
  const std::array<double, 4>& max_difference() const { return max_diff_; }
  std::uint64_t compared() const { return compared_; }

 private:
  const ReplaySource& source_;
  std::array<double, 4> max_diff_{};
  std::uint64_t compared_ = 0;
};

}  // namespace tricopter::fc
