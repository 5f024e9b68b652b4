// The Cortex-M7 replay image: the generated L-NMPC (double, or float with
// MCU_L_NMPC_FLOAT) runs over recorded flight-loop inputs compiled in
// (replay_data.cpp, gen_replay_data.py) exactly as the loop runs it
// (l_nmpc_replay.hpp), and prints over semihosting, per sample,
//   u <sample> <status> <u0 bits as hex>...      the controls, exactly
//   c <sample> <prep> <feedback> <shift>         SysTick ticks of each phase
// then `calib <instructions> <ticks>` (a loop of known length: the ticks per
// instruction under qemu -icount), `stack <bytes>` (painted: the most any
// sample used below main's frame), `solver <sizeof>` and `end`; the float
// image first prints `double_calls <arithmetic> <conversions>`: the calls of
// software double-precision routines in the replay (count_double_calls.cpp).
// Command line (qemu -append): [offset count]: rows offset.. of the data.
#include "l_nmpc_replay.hpp"
#include "replay_data.hpp"
#include "semihosting.hpp"

#include <cstdint>
#include <cstring>
#include <type_traits>

#ifdef MCU_L_NMPC_FLOAT
#include "l_nmpc_float_model.hpp"
using Model = nmpc_generated::l_nmpc_float::Model;
#else
#include "l_nmpc_model.hpp"
using Model = nmpc_generated::l_nmpc::Model;
#endif
#include "nmpc/rti.hpp"

using Solver = nmpc::RtiSolver<Model>;
static_assert(std::is_same_v<mcu::ReplayScalar, Solver::Scalar>, "the data are in the solver's scalar");
static_assert(mcu::kReplayWidth == mcu::replay_row_width<Solver>() && mcu::kReplayNp == Solver::NP &&
                  mcu::kReplayNod == Solver::NOD && mcu::kReplayNy == Solver::NY && mcu::kReplayNyN == Solver::NYN,
              "the recording's columns are this problem's");

extern "C" std::uint32_t _sstack[];
#ifdef MCU_L_NMPC_FLOAT
extern "C" volatile std::uint32_t g_double_calls, g_double_conversions;  // count_double_calls.cpp
#endif

namespace {

Solver g_solver;  // static storage: .bss, no heap

// SysTick (ARMv7-M): a 24-bit down-counter on the core clock, free-running.
volatile std::uint32_t* const kSystCsr = reinterpret_cast<volatile std::uint32_t*>(0xE000E010);
volatile std::uint32_t* const kSystRvr = reinterpret_cast<volatile std::uint32_t*>(0xE000E014);
volatile std::uint32_t* const kSystCvr = reinterpret_cast<volatile std::uint32_t*>(0xE000E018);
constexpr std::uint32_t kMask = 0xFFFFFF;
std::uint32_t ticks_between(std::uint32_t earlier, std::uint32_t later) { return (earlier - later) & kMask; }

constexpr std::uint32_t kPaint = 0xC0FFEE11u;

const char* parse_uint(const char* s, int* v) {
  while (*s == ' ') ++s;
  if (*s < '0' || *s > '9') return nullptr;
  int x = 0;
  while (*s >= '0' && *s <= '9') x = 10 * x + (*s++ - '0');
  *v = x;
  return s;
}

void write_bits(Solver::Scalar v) {
  if constexpr (sizeof v == 4) {
    std::uint32_t b;
    std::memcpy(&b, &v, 4);
    mcu::write_hex32(b);
  } else {
    std::uint64_t b;
    std::memcpy(&b, &v, 8);
    mcu::write_hex64(b);
  }
}

// 2 instructions (subs, bne) per iteration, plus 1 (mov) before.
__attribute__((noinline)) void known_loop(std::uint32_t n) {
  __asm__ volatile(
      "mov r0, %0\n"
      "1: subs r0, r0, #1\n"
      "bne 1b\n" ::"r"(n)
      : "r0", "cc");
}

}  // namespace

int main() {
  int offset = 0, count = mcu::kReplaySamples;
  char cmdline[128];
  if (mcu::command_line(cmdline, sizeof cmdline)) {
    const char* s = cmdline;
    while (*s != '\0' && *s != ' ') ++s;  // the program's name
    int o = 0, c = 0;
    if (const char* rest = parse_uint(s, &o); rest != nullptr && parse_uint(rest, &c) != nullptr) offset = o, count = c;
  }
  if (offset < 0 || count <= 0 || offset + count > mcu::kReplaySamples) {
    mcu::write("FATAL: rows out of range\n");
    return 2;
  }
  *kSystRvr = kMask;
  *kSystCvr = 0;
  *kSystCsr = 5;  // enabled, processor clock, no interrupt

  // Paint the free stack below this frame (a margin for the calls below).
  std::uint32_t* sp;
  __asm__ volatile("mov %0, sp" : "=r"(sp));
  std::uint32_t* const paint_end = sp - 64;
  for (std::uint32_t* w = _sstack; w < paint_end; ++w) *w = kPaint;

#ifdef MCU_L_NMPC_FLOAT
  const std::uint32_t double_calls_before = g_double_calls, double_conversions_before = g_double_conversions;
#endif
  std::uint32_t t[4];
  auto lap = [&t](int k) { t[k] = *kSystCvr; };
  for (int i = offset; i < offset + count; ++i) {
    Solver::VecU u0;
    const nmpc::SolverStatus st = mcu::replay_sample(g_solver, mcu::kReplayData[i], u0, lap);
    mcu::write("u ");
    mcu::write_uint(static_cast<std::uint64_t>(mcu::kReplayFirstSample + i));
    mcu::write(" ");
    mcu::write_uint(static_cast<std::uint64_t>(st));
    for (int j = 0; j < Solver::NU; ++j) {
      mcu::write(" ");
      write_bits(u0(j));
    }
    mcu::write("\nc ");
    mcu::write_uint(static_cast<std::uint64_t>(mcu::kReplayFirstSample + i));
    for (int k = 0; k < 3; ++k) {
      mcu::write(" ");
      mcu::write_uint(ticks_between(t[k], t[k + 1]));
    }
    mcu::write("\n");
  }
#ifdef MCU_L_NMPC_FLOAT
  mcu::write("double_calls ");
  mcu::write_uint(g_double_calls - double_calls_before);
  mcu::write(" ");
  mcu::write_uint(g_double_conversions - double_conversions_before);
  mcu::write("\n");
#endif
  const std::uint32_t* lowest = _sstack;
  while (lowest < paint_end && *lowest == kPaint) ++lowest;
  constexpr std::uint32_t kLoop = 1000000;
  const std::uint32_t c0 = *kSystCvr;
  known_loop(kLoop);
  const std::uint32_t c1 = *kSystCvr;
  mcu::write("calib ");
  mcu::write_uint(2 * kLoop + 1);
  mcu::write(" ");
  mcu::write_uint(ticks_between(c0, c1));
  mcu::write("\nstack ");
  mcu::write_uint(static_cast<std::uint64_t>(reinterpret_cast<std::uintptr_t>(sp) - reinterpret_cast<std::uintptr_t>(lowest)));
  mcu::write("\nsolver ");
  mcu::write_uint(sizeof(Solver));
  mcu::write("\nend\n");
  return 0;
}
