#include "hal/replay_source.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace tricopter::fc {
namespace {

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  return out;
}

}  // namespace

bool ReplaySource::load(const std::string& path, std::string* error) {
  std::ifstream in(path);
  if (!in) {
    if (error) *error = "cannot open replay log " + path;
    return false;
  }
  std::string line;
  if (!std::getline(in, line)) {
    if (error) *error = path + ": empty file";
    return false;
  }
  const std::vector<std::string> header = split(line);
  auto column = [&](const std::string& name, int* index) {
    const auto it = std::find(header.begin(), header.end(), name);
    if (it == header.end()) {
      if (error) *error = path + ": no column '" + name + "' (a log.csv of tricopter-sim is needed)";
      return false;
    }
    *index = static_cast<int>(it - header.begin());
    return true;
  };
  static const char* kState[12] = {"x", "y", "z", "u", "v", "w", "phi", "theta", "psi", "p", "q", "r"};
  static const char* kInput[4] = {"Om1", "Om2", "Om3", "mu"};
  int t_col = 0, meas[16], ref[3], cmd[4];
  if (!column("t", &t_col)) return false;
  for (int i = 0; i < 12; ++i) {
    if (!column(std::string(kState[i]) + "_meas", &meas[i])) return false;
  }
  for (int i = 0; i < 4; ++i) {
    if (!column(std::string(kInput[i]) + "_meas", &meas[12 + i]) || !column(kInput[i], &cmd[i])) return false;
  }
  const char* kRef[3] = {"x_ref", "y_ref", "z_ref"};
  for (int i = 0; i < 3; ++i) {
    if (!column(kRef[i], &ref[i])) return false;
  }
  measurements_.clear();
  setpoints_m_.clear();
  commands_.clear();
  t_s_.clear();
  for (long row = 2; std::getline(in, line); ++row) {
    if (line.empty()) continue;
    const std::vector<std::string> cells = split(line);
    if (cells.size() != header.size()) {
      if (error) *error = path + ":" + std::to_string(row) + ": " + std::to_string(cells.size()) + " cells, header has " +
                          std::to_string(header.size());
      return false;
    }
    auto value = [&](int c) { return std::strtod(cells[static_cast<std::size_t>(c)].c_str(), nullptr); };
    Measurement m;
    for (int i = 0; i < 12; ++i) m.state[i] = value(meas[i]);
    for (int i = 0; i < 4; ++i) m.applied_input[i] = value(meas[12 + i]);
    measurements_.push_back(m);
    setpoints_m_.push_back({value(ref[0]), value(ref[1]), value(ref[2])});
    commands_.push_back({value(cmd[0]), value(cmd[1]), value(cmd[2]), value(cmd[3])});
    t_s_.push_back(value(t_col));
  }
  if (measurements_.empty()) {
    if (error) *error = path + ": no rows";
    return false;
  }
  next_ = 0;
  return true;
}

Receive ReplaySource::receive(std::uint64_t, TimedMeasurement& out) {
  if (next_ >= measurements_.size()) return Receive::kEnd;
  const std::size_t k = next_++;
  out.z = measurements_[k];
  const std::size_t last = setpoints_m_.size() - 1;
  for (std::size_t j = 0; j < out.setpoints_m.size(); ++j) out.setpoints_m[j] = setpoints_m_[std::min(k + j, last)];
  out.stamp_ns = static_cast<std::uint64_t>(std::llround(t_s_[k] * 1e9));
  out.sequence = static_cast<std::uint32_t>(k);
  out.received_ns = Clock::now_ns();
  return Receive::kMeasurement;
}

bool ReplayCheck::send(const sitl::CommandMsg& command) {
  const std::size_t k = command.measurement_sequence;
  if (k >= source_.rows()) return false;
  const std::array<double, 4>& recorded = source_.recorded_command(k);
  for (int i = 0; i < 4; ++i) max_diff_[i] = std::max(max_diff_[i], std::fabs(command.command[i] - recorded[i]));
  ++compared_;
  return true;
}

}  // namespace tricopter::fc
