// l-nmpc-replay: the host's reference for the Cortex-M7 replay images. Runs
// the host's generated L-NMPC (double or float) over rows of a recording
// (tricopter-sim --record-l-nmpc) with the image's code (l_nmpc_replay.hpp)
// and prints the image's `u` lines; --flight prints the flight loop's own
// controls and statuses of those rows instead (the recording's u_*, status).
//
//   l-nmpc-replay double|float CSV FIRST COUNT [--flight]
//
// The float solver gets each double rounded to the nearest float, as
// gen_replay_data.py writes the float image's data.
#include "l_nmpc_float_model.hpp"
#include "l_nmpc_model.hpp"
#include "l_nmpc_replay.hpp"
#include "nmpc/rti.hpp"

#include <cinttypes>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

namespace {

std::vector<std::vector<double>> read_rows(const char* path) {
  std::ifstream in(path);
  std::string line;
  std::vector<std::vector<double>> rows;
  if (!std::getline(in, line)) return rows;  // the header
  while (std::getline(in, line)) {
    std::vector<double> r;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) r.push_back(std::strtod(cell.c_str(), nullptr));
    rows.push_back(std::move(r));
  }
  return rows;
}

void print_bits(double v) { std::uint64_t b; std::memcpy(&b, &v, 8); std::printf(" %016" PRIx64, b); }
void print_bits(float v) { std::uint32_t b; std::memcpy(&b, &v, 4); std::printf(" %08" PRIx32, b); }

template <class Model>
int replay(const std::vector<std::vector<double>>& rows, int first, int count, bool flight) {
  using Solver = nmpc::RtiSolver<Model>;
  using S = typename Solver::Scalar;
  constexpr int kW = mcu::replay_row_width<Solver>();
  auto solver = std::make_unique<Solver>();
  for (int k = first; k < first + count; ++k) {
    const std::vector<double>& r = rows.at(static_cast<std::size_t>(k));
    if (static_cast<int>(r[0]) != k || static_cast<int>(r.size()) != 1 + kW + Solver::NU + 1) {
      std::fprintf(stderr, "l-nmpc-replay: row %d is not sample %d of this problem\n", k, k);
      return 1;
    }
    if (flight) {
      std::printf("u %d %d", k, static_cast<int>(r[1 + kW + Solver::NU]));
      for (int j = 0; j < Solver::NU; ++j) print_bits(static_cast<S>(r[1 + kW + j]));
      std::printf("\n");
      continue;
    }
    S row[kW];
    for (int j = 0; j < kW; ++j) row[j] = static_cast<S>(r[1 + j]);
    typename Solver::VecU u0;
    const nmpc::SolverStatus st = mcu::replay_sample(*solver, row, u0);
    std::printf("u %d %d", k, static_cast<int>(st));
    for (int j = 0; j < Solver::NU; ++j) print_bits(u0(j));
    std::printf("\n");
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 5 || (std::strcmp(argv[1], "double") != 0 && std::strcmp(argv[1], "float") != 0)) {
    std::fprintf(stderr, "usage: l-nmpc-replay double|float CSV FIRST COUNT [--flight]\n");
    return 2;
  }
  const auto rows = read_rows(argv[2]);
  const int first = std::atoi(argv[3]), count = std::atoi(argv[4]);
  const bool flight = argc > 5 && std::strcmp(argv[5], "--flight") == 0;
  if (first < 0 || count <= 0 || static_cast<std::size_t>(first + count) > rows.size()) {
    std::fprintf(stderr, "l-nmpc-replay: rows %d..%d not in %s (%zu rows)\n", first, first + count - 1, argv[2], rows.size());
    return 2;
  }
  return std::strcmp(argv[1], "float") == 0 ? replay<nmpc_generated::l_nmpc_float::Model>(rows, first, count, flight)
                                            : replay<nmpc_generated::l_nmpc::Model>(rows, first, count, flight);
}
