// Summary statistics of measured times (or any samples): median, 99th
// percentile and maximum, as every report of this project gives them.
#pragma once

#include <algorithm>
#include <cstddef>
#include <vector>

namespace nmpc {

struct SampleStats {
  double median = 0.0, p99 = 0.0, max = 0.0;
};

// Nearest-rank quantiles of v (taken by value: it is sorted); zeros when empty.
inline SampleStats sample_stats(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  const auto at = [&](double q) { return v[std::min(v.size() - 1, static_cast<std::size_t>(q * (v.size() - 1) + 0.5))]; };
  return {at(0.5), at(0.99), v.back()};
}

}  // namespace nmpc
