// The cascade flight loop against the CVODE plant, one sample at a time, for
// the flight-loop and supervisor tests (tests/src/).
#pragma once

#include "sim/plant.hpp"
#include "tricopter/flight_loop.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <string>

namespace tricopter::test {

using tricopter::FlightLoop;
using tricopter::FlightLoopSettings;
using tricopter::LoopOutput;
using tricopter::Measurement;

// A hover at 1.5 m, flown from the ground: the loop against the plant,
// measurements noise-free.
struct Flight {
  explicit Flight(const FlightLoopSettings& settings = {})
      : plant(nmpc::sim::load_tricopter_params(std::string(NMPC_CONFIG_DIR) + "/tricopter.yaml")),
        loop(std::make_unique<FlightLoop>(settings)) {
    EXPECT_EQ(plant.reset(nmpc::sim::State{}), nmpc::sim::PlantStatus::kOk);
    for (auto& p : preview) p = {0.0, 0.0, 1.5};
  }
  Measurement measure() const {
    Measurement m;
    for (int i = 0; i < 12; ++i) m.state[i] = plant.state()[i];
    for (int i = 0; i < 4; ++i) m.applied_input[i] = plant.applied_input()[i];
    return m;
  }
  const LoopOutput& step(const Measurement& m) { return step(&m); }
  // m == nullptr: no measurement this sample.
  const LoopOutput& step(const Measurement* m) {
    const LoopOutput& out = loop->step(m, preview);
    EXPECT_EQ(plant.step(out.command, plant.params().KF0 * KF_factor, plant.params().Ktau0, 0.01),
              nmpc::sim::PlantStatus::kOk);
    return out;
  }
  const LoopOutput& step() {
    const Measurement m = measure();
    return step(&m);
  }
  // `samples` samples with the measurement as it is; the envelope and the
  // health bits seen on the way are accumulated below.
  void fly(int samples) {
    for (int k = 0; k < samples; ++k) {
      const LoopOutput& out = step();
      record(out);
    }
  }
  void record(const LoopOutput& out) {
    const auto& x = plant.state();
    if (out.estimator_running) min_altitude_m = std::min(min_altitude_m, x[2]);
    max_tilt_rad = std::max({max_tilt_rad, std::fabs(x[6]), std::fabs(x[7])});
    for (int b = 0; b < tricopter::kHealthBitCount; ++b) {
      if (out.health & (1u << b)) ++health_samples[b];
    }
    for (double v : out.command) all_finite = all_finite && std::isfinite(v);
  }
  int seen(std::uint32_t bit) const {
    for (int b = 0; b < tricopter::kHealthBitCount; ++b) {
      if (bit == (1u << b)) return health_samples[b];
    }
    return -1;
  }

  nmpc::sim::Plant plant;
  std::unique_ptr<FlightLoop> loop;  // ~1 MB of solvers
  FlightLoop::PositionPreview preview{};
  double KF_factor = 1.0;  // the plant's K_F over Table I's
  double min_altitude_m = 1e9, max_tilt_rad = 0.0;  // true, from the plant (airborne samples)
  std::array<int, tricopter::kHealthBitCount> health_samples{};
  bool all_finite = true;
};

inline void expect_command_within_limits(const LoopOutput& out, const FlightLoopSettings& s) {
  for (int i = 0; i < 3; ++i) {
    EXPECT_TRUE(std::isfinite(out.command[i]));
    EXPECT_GE(out.command[i], 0.0);
    EXPECT_LE(out.command[i], s.rotor_speed_max_rad_s);
  }
  EXPECT_LE(std::fabs(out.command[3]), s.tilt_max_rad);
}

}  // namespace tricopter::test
