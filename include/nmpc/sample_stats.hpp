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

// The nearest-rank q-quantile (q in [0, 1]) of sorted, non-empty samples: the
// one rule every figure of this project uses.
inline double quantile(const std::vector<double>& sorted, double q) {
  return sorted[std::min(sorted.size() - 1, static_cast<std::size_t>(q * (sorted.size() - 1) + 0.5))];
}

// Median, p99 and maximum of v (taken by value: it is sorted); zeros when empty.
inline SampleStats sample_stats(std::vector<double> v) {
  if (v.empty()) return {};
  std::sort(v.begin(), v.end());
  return {quantile(v, 0.5), quantile(v, 0.99), v.back()};
}

}  // namespace nmpc
