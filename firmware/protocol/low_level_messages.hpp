// The split cascade's two messages over the serial link (serial_frame.hpp):
// the flight computer sends the L-NMPC's input of each sample
// (tricopter::LowLevelInput), the microcontroller answers with the same
// sequence number: the L-NMPC's output, the actuator command it computed and
// its link figures. Little-endian, doubles IEEE 754 binary64, written byte by
// byte (no struct punning). No heap, no exceptions; builds for arm-none-eabi.
//
// kLowInput  (129 bytes): attitude_rad[3], high_share_rad_s[3], KF, Ktau,
//            moment_disturbance_Nm[2], attitude_state[6] (16 doubles), flags (u8)
// kMcuReply  (96 bytes):  low_share_rad_s[3], tilt_rad, command[4] (8 doubles),
//            status (u8), qp_iterations (u16), health (u32), mcu_flags (u8),
//            frames_received, crc_rejects, header_rejects, timeouts,
//            sequence_missed, feedback_ticks (u32 each)
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "protocol/serial_frame.hpp"
#include "tricopter/low_level_data.hpp"

namespace tricopter::serial {

enum class MessageType : std::uint8_t {
  kLowInput = 1,  // flight computer -> microcontroller
  kMcuReply = 2,  // microcontroller -> flight computer
};
inline constexpr std::size_t kLowInputPayload = 16 * 8 + 1;
inline constexpr std::size_t kMcuReplyPayload = 8 * 8 + 1 + 2 + 4 + 1 + 6 * 4;

// McuReply::mcu_flags.
enum McuFlag : std::uint8_t {
  kMcuLinkLost = 1u << 0,     // sent on the MCU's timeout (no input): the command is its safe command
  kMcuLinkWasLost = 1u << 1,  // a timeout happened since the MCU's last answer
};

struct McuReply {
  LowLevelOutput low;
  std::array<double, 4> command{};  // to the actuators: Omega1..3 [rad/s], mu [rad]
  std::uint8_t mcu_flags = 0;       // McuFlag
  // The MCU's figures since it started.
  std::uint32_t frames_received = 0, crc_rejects = 0, header_rejects = 0, timeouts = 0, sequence_missed = 0;
  std::uint32_t feedback_ticks = 0;  // SysTick ticks (core clock) of this answer's L-NMPC feedback
};

// Payload lengths of the two types (a FrameSpec).
int low_level_frame_spec(std::uint8_t type);

// encode_*: one complete frame into buf, its size (0 if capacity is too small).
std::size_t encode(std::uint16_t sequence, const LowLevelInput& in, std::uint8_t* buf, std::size_t capacity);
std::size_t encode(std::uint16_t sequence, const McuReply& r, std::uint8_t* buf, std::size_t capacity);
// decode: true and `out` filled if the frame is of that type and length (and
// a status a solver can return); `out` untouched otherwise.
bool decode(const Frame& f, LowLevelInput& out);
bool decode(const Frame& f, McuReply& out);

}  // namespace tricopter::serial
