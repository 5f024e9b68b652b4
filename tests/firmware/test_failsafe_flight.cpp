// The firmware's loop (FlightComputer: boundary guard, FlightLoop, feedback
// first) in closed loop with the CVODE plant behind an in-process HAL backend:
// a measurement dropout in flight ends in a level, slow descent, a landing and
// idle motors; measurements back, it takes off again. Feedback first, the
// scheme with the split between command and preparation.
#include "app/flight_computer.hpp"

#include "sim/plant.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

namespace {

using tricopter::fc::Receive;
using tricopter::fc::TimedMeasurement;
using tricopter::sitl::Mode;

// The plant as the flight computer's HAL: receive() measures it (or not, in a
// dropout), send() applies the command for one sample. Noise-free.
class PlantBackend final : public tricopter::fc::MeasurementSource, public tricopter::fc::CommandSink {
 public:
  explicit PlantBackend(int samples)
      : plant(nmpc::sim::load_tricopter_params(std::string(NMPC_CONFIG_DIR) + "/tricopter.yaml")), samples_(samples) {
    EXPECT_EQ(plant.reset(nmpc::sim::State{}), nmpc::sim::PlantStatus::kOk);
  }
  Receive receive(std::uint64_t, TimedMeasurement& out) override {
    if (k_ >= samples_) return Receive::kEnd;
    if (k_ >= dropout_from && k_ < dropout_until) return Receive::kTimeout;
    for (int i = 0; i < 12; ++i) out.z.state[i] = plant.state()[i];
    for (int i = 0; i < 4; ++i) out.z.applied_input[i] = plant.applied_input()[i];
    for (auto& p : out.setpoints_m) p = {0.0, 0.0, 1.5};
    out.sequence = static_cast<std::uint32_t>(k_);
    out.received_ns = tricopter::fc::Clock::now_ns();
    return Receive::kMeasurement;
  }
  bool send(const tricopter::sitl::CommandMsg& c) override {
    modes.push_back(c.mode);
    commands.push_back(c.command);
    EXPECT_EQ(plant.step(c.command, 0.01), nmpc::sim::PlantStatus::kOk) << k_;
    z.push_back(plant.state()[2]);
    w.push_back(plant.state()[5]);
    tilt.push_back(std::max(std::fabs(plant.state()[6]), std::fabs(plant.state()[7])));
    ground.push_back(plant.on_ground());
    ++k_;
    return true;
  }

  nmpc::sim::Plant plant;
  int dropout_from = 1 << 30, dropout_until = 1 << 30;
  std::vector<Mode> modes;
  std::vector<tricopter::Input> commands;
  std::vector<double> z, w, tilt;
  std::vector<bool> ground;

 private:
  int samples_;
  int k_ = 0;
};

TEST(FailsafeFlight, DropoutInFlightDescendsLandsIdlesAndRecovers) {
  tricopter::FlightLoopSettings ls;
  ls.rti_scheme = tricopter::RtiScheme::kFeedbackFirst;
  auto loop = std::make_unique<tricopter::FlightLoop>(ls);
  PlantBackend hw(1400);
  hw.dropout_from = 300;    // 3 s of hover, then no measurements ...
  hw.dropout_until = 1100;  // ... for 8 s
  tricopter::fc::FlightComputerSettings s;
  s.pace = tricopter::fc::Pace::kFreeRun;
  s.boundary.missing_limit = 5;
  s.boundary.descent_rate_m_s = 0.5;
  tricopter::fc::FlightComputer fc(*loop, hw, hw, nullptr, s);
  const std::atomic<bool> stop{false};
  EXPECT_EQ(fc.run(stop), tricopter::fc::Exit::kSourceEnded);

  ASSERT_EQ(hw.modes.size(), 1400u);
  EXPECT_NEAR(hw.z[299], 1.5, 0.1);
  for (int k = 300; k < 304; ++k) EXPECT_EQ(hw.modes[k], Mode::kPredicting) << k;
  EXPECT_EQ(hw.modes[304], Mode::kFailsafeDescent);
  int landed = -1, idle = -1;
  double touchdown_speed = 0.0;
  for (int k = 304; k < 1100; ++k) {
    if (idle < 0 && hw.modes[k] == Mode::kIdle) idle = k;
    if (landed < 0 && hw.ground[k]) {
      landed = k;
      touchdown_speed = -hw.w[k - 1];
    }
    if (idle < 0) {
      EXPECT_LT(hw.tilt[k], 0.1) << "not level in the descent at sample " << k;
      EXPECT_GT(hw.w[k], -1.2 * s.boundary.descent_rate_m_s) << "descending too fast at sample " << k;
    }
  }
  // ~1.5 m at 0.5 m/s and the 2 s margin: idle ~5 s after the failsafe began
  // (the estimate's altitude at entry sets it), a few centimetres above the
  // ground; a short drop from there.
  ASSERT_NEAR(idle, 304 + 500, 10);
  EXPECT_LT(hw.z[idle - 1], 0.05);
  ASSERT_GT(landed, 0) << "never landed";
  EXPECT_LT(landed - idle, 20);
  EXPECT_LT(touchdown_speed, 1.0);
  for (int k = idle; k < 1100; ++k) {
    EXPECT_EQ(hw.modes[k], Mode::kIdle) << k;
    EXPECT_EQ(hw.commands[k], (tricopter::Input{0, 0, 0, 0})) << k;
  }
  for (int k = landed; k < 1100; ++k) EXPECT_TRUE(hw.ground[k]) << k;
  // Measurements back: three valid ones, then the mission again from the ground.
  EXPECT_EQ(hw.modes[1102], Mode::kNormal);
  EXPECT_NEAR(hw.z[1399], 1.5, 0.2);
  const tricopter::fc::BoundaryCounts& b = fc.boundary();
  EXPECT_EQ(b.failsafe_entries, 1u);
  EXPECT_EQ(b.idle_entries, 1u);
  EXPECT_EQ(b.recoveries, 1u);
  EXPECT_EQ(b.late, 800u);
  const tricopter::sitl::ReportMsg r = fc.report({}, 0);
  EXPECT_EQ(r.samples, 1400u);
  EXPECT_EQ(r.solver_failures, 0u);
  EXPECT_EQ(r.failsafe_entries, 1u);
}

}  // namespace
