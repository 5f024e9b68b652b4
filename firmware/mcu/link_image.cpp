// l-nmpc-link: the split cascade's microcontroller program (firmware/README.md,
// "Split cascade"). The L-NMPC of the flight loop (tricopter::LowLevelController,
// the same class the loop runs in-process) on the inputs the flight computer
// sends over UART0 (protocol/low_level_messages.hpp), in a loop:
//   read an input frame -> feedback -> combine Omega* and Omega+ into the
//   actuator command -> write the answer frame -> prepare for the next sample.
// On a vehicle the MCU drives the ESCs and the tilt servo with that command;
// in SITL the flight computer forwards it to the plant (lock-step).
//
// Link loss: once a first frame has arrived, no valid input frame within the
// timeout (SysTick, 25 MHz core clock on mps2-an500) is a lost link. The MCU
// then commands its safe command, the supervisor's idle one (rotors stopped,
// tilt centred, as FlightLoop commands when landed or refusing: with no
// estimate of the state coming, the attitude cannot be controlled), sends a
// kMcuLinkLost frame with it once per timeout, and flags kMcuLinkWasLost in
// its next answer. Command line (qemu -append): [timeout_ms] (default 500:
// the flight computer runs emulated in SITL; a vehicle would use ~3 samples).
// Progress over semihosting: "l-nmpc-link: ..." lines (start, link lost, back).
#include <cstdint>

#include "cmsdk_uart.hpp"
#include "l_nmpc_model.hpp"
#include "protocol/low_level_messages.hpp"
#include "semihosting.hpp"
#include "tricopter/allocation.hpp"
#include "tricopter/low_level.hpp"

namespace {

using Controller = tricopter::LowLevelController<nmpc_generated::l_nmpc::Model>;
Controller g_controller;  // static storage: .bss, no heap

volatile std::uint32_t* const kSystCsr = reinterpret_cast<volatile std::uint32_t*>(0xE000E010);
volatile std::uint32_t* const kSystRvr = reinterpret_cast<volatile std::uint32_t*>(0xE000E014);
volatile std::uint32_t* const kSystCvr = reinterpret_cast<volatile std::uint32_t*>(0xE000E018);
constexpr std::uint32_t kMask = 0xFFFFFF;
constexpr std::uint32_t kTicksPerMs = 25000;  // mps2-an500: SysTick on the 25 MHz core clock

// Elapsed SysTick ticks, accumulated over the 24-bit counter's wraps (called
// far more often than once per wrap, 0.67 s).
class Ticks {
 public:
  Ticks() : last_(*kSystCvr) {}
  std::uint64_t now() {
    const std::uint32_t c = *kSystCvr;
    total_ += (last_ - c) & kMask;  // a down-counter
    last_ = c;
    return total_;
  }

 private:
  std::uint32_t last_;
  std::uint64_t total_ = 0;
};

std::uint32_t parse_timeout_ms(const char* s, std::uint32_t fallback) {
  while (*s != '\0' && *s != ' ') ++s;  // the program's name
  while (*s == ' ') ++s;
  if (*s < '0' || *s > '9') return fallback;
  std::uint32_t v = 0;
  while (*s >= '0' && *s <= '9') v = 10 * v + static_cast<std::uint32_t>(*s++ - '0');
  return v > 0 ? v : fallback;
}

// The actuator command of the two shares, as the flight loop combines them.
std::array<double, 4> actuator_command(const tricopter::LowLevelInput& in, const tricopter::LowLevelOutput& out) {
  const tricopter::RotorSpeeds omega =
      tricopter::combine_shares(in.high_share_rad_s, out.low_share_rad_s, tricopter::kRotorSpeedMaxRadS);
  const double tilt = out.tilt_rad < -tricopter::kTiltMaxRad ? -tricopter::kTiltMaxRad
                      : out.tilt_rad > tricopter::kTiltMaxRad ? tricopter::kTiltMaxRad
                                                              : out.tilt_rad;
  return {omega[0], omega[1], omega[2], tilt};
}

}  // namespace

int main() {
  std::uint32_t timeout_ms = 500;
  char cmdline[64];
  if (mcu::command_line(cmdline, sizeof cmdline)) timeout_ms = parse_timeout_ms(cmdline, timeout_ms);
  *kSystRvr = kMask;
  *kSystCvr = 0;
  *kSystCsr = 5;  // enabled, processor clock, no interrupt
  mcu::CmsdkUart uart;
  uart.enable();
  mcu::write("l-nmpc-link: waiting on UART0, link timeout ");
  mcu::write_uint(timeout_ms);
  mcu::write(" ms\n");

  Ticks ticks;
  const std::uint64_t timeout_ticks = static_cast<std::uint64_t>(timeout_ms) * kTicksPerMs;
  tricopter::serial::Deframer deframer(tricopter::serial::low_level_frame_spec);
  tricopter::serial::SequenceGaps gaps;
  tricopter::serial::McuReply reply;
  std::uint8_t frame[tricopter::serial::kMaxFrame];
  bool linked = false, lost = false, was_lost = false;
  std::uint16_t lost_sequence = 0;
  tricopter::LowLevelOutput kept;  // the last feedback's: a sample without one keeps it, as the loop does
  std::uint64_t last_input = ticks.now();
  for (;;) {
    std::uint8_t byte;
    tricopter::serial::Frame f;
    tricopter::LowLevelInput in;
    bool got = false;
    if (uart.read(byte)) {
      deframer.push(byte);
      while (!got && deframer.pop(f)) got = tricopter::serial::decode(f, in);
    }
    const tricopter::serial::DeframerCounts& dc = deframer.counts();
    reply.crc_rejects = static_cast<std::uint32_t>(dc.crc_rejects);
    reply.header_rejects = static_cast<std::uint32_t>(dc.header_rejects);
    if (!got) {
      if (linked && ticks.now() - last_input > timeout_ticks) {
        // Lost: the safe command, said once per timeout.
        if (!lost) mcu::write("l-nmpc-link: link lost: rotors idle\n");
        lost = was_lost = true;
        ++reply.timeouts;
        reply.mcu_flags = tricopter::serial::kMcuLinkLost;
        reply.low = {};
        reply.command = {0.0, 0.0, 0.0, 0.0};
        const std::size_t n = tricopter::serial::encode(++lost_sequence, reply, frame, sizeof frame);
        uart.write(frame, n);
        last_input = ticks.now();
      }
      continue;
    }
    last_input = ticks.now();
    if (!linked) mcu::write("l-nmpc-link: linked\n");
    if (lost) mcu::write("l-nmpc-link: link back\n");
    linked = true;
    lost = false;
    ++reply.frames_received;
    if (gaps.accept(f.sequence) < 0) continue;  // a repeat: answered already
    reply.sequence_missed = static_cast<std::uint32_t>(gaps.missed());
    if (in.flags & tricopter::kLowReset) g_controller.reset();  // the loop was reset
    const std::uint64_t t0 = ticks.now();
    if (in.flags & tricopter::kLowReset) kept = {};
    if (in.flags & tricopter::kLowRun) kept = g_controller.feedback(in);
    reply.low = kept;
    reply.feedback_ticks = static_cast<std::uint32_t>(ticks.now() - t0);
    reply.command = actuator_command(in, reply.low);
    reply.mcu_flags = was_lost ? tricopter::serial::kMcuLinkWasLost : 0;
    was_lost = false;
    const std::size_t n = tricopter::serial::encode(f.sequence, reply, frame, sizeof frame);
    uart.write(frame, n);
    g_controller.prepare(in);
    last_input = ticks.now();  // the preparation is the MCU's time, not the link's
  }
}
