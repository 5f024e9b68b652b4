// The split cascade's messages (low_level_messages.hpp).
#include "protocol/low_level_messages.hpp"

#include "protocol/byte_io.hpp"

#include <cstring>

namespace tricopter::serial {
namespace {

using byte_io::Reader;
using byte_io::Writer;

}  // namespace

int low_level_frame_spec(std::uint8_t type) {
  switch (type) {
    case static_cast<std::uint8_t>(MessageType::kLowInput): return static_cast<int>(kLowInputPayload);
    case static_cast<std::uint8_t>(MessageType::kMcuReply): return static_cast<int>(kMcuReplyPayload);
    default: return -1;
  }
}

std::size_t encode(std::uint16_t sequence, const LowLevelInput& in, std::uint8_t* buf, std::size_t capacity) {
  std::uint8_t p[kLowInputPayload];
  Writer w(p);
  w.f64s(in.attitude_rad);
  w.f64s(in.high_share_rad_s);
  w.f64(in.KF);
  w.f64(in.Ktau);
  w.f64s(in.moment_disturbance_Nm);
  w.f64s(in.attitude_state);
  w.u8(in.flags);
  return encode_frame(static_cast<std::uint8_t>(MessageType::kLowInput), sequence, p, w.size(), buf, capacity);
}

std::size_t encode(std::uint16_t sequence, const McuReply& r, std::uint8_t* buf, std::size_t capacity) {
  std::uint8_t p[kMcuReplyPayload];
  Writer w(p);
  w.f64s(r.low.low_share_rad_s);
  w.f64(r.low.tilt_rad);
  w.f64s(r.command);
  w.u8(static_cast<std::uint8_t>(r.low.status));
  w.u16(static_cast<std::uint16_t>(r.low.qp_iterations < 0 ? 0 : r.low.qp_iterations > 0xFFFF ? 0xFFFF : r.low.qp_iterations));
  w.u32(r.low.health);
  w.u8(r.mcu_flags);
  for (std::uint32_t v : {r.frames_received, r.crc_rejects, r.header_rejects, r.timeouts, r.sequence_missed, r.feedback_ticks}) {
    w.u32(v);
  }
  return encode_frame(static_cast<std::uint8_t>(MessageType::kMcuReply), sequence, p, w.size(), buf, capacity);
}

bool decode(const Frame& f, LowLevelInput& out) {
  if (f.type != static_cast<std::uint8_t>(MessageType::kLowInput) || f.size != kLowInputPayload) return false;
  Reader r(f.payload.data());
  LowLevelInput in;
  r.f64s(in.attitude_rad);
  r.f64s(in.high_share_rad_s);
  in.KF = r.f64();
  in.Ktau = r.f64();
  r.f64s(in.moment_disturbance_Nm);
  r.f64s(in.attitude_state);
  in.flags = r.u8();
  out = in;
  return true;
}

bool decode(const Frame& f, McuReply& out) {
  if (f.type != static_cast<std::uint8_t>(MessageType::kMcuReply) || f.size != kMcuReplyPayload) return false;
  Reader r(f.payload.data());
  McuReply m;
  r.f64s(m.low.low_share_rad_s);
  m.low.tilt_rad = r.f64();
  r.f64s(m.command);
  const std::uint8_t status = r.u8();
  if (status > static_cast<std::uint8_t>(nmpc::SolverStatus::kNumericalError)) return false;
  m.low.status = static_cast<nmpc::SolverStatus>(status);
  m.low.qp_iterations = r.u16();
  m.low.health = r.u32();
  m.mcu_flags = r.u8();
  m.frames_received = r.u32();
  m.crc_rejects = r.u32();
  m.header_rejects = r.u32();
  m.timeouts = r.u32();
  m.sequence_missed = r.u32();
  m.feedback_ticks = r.u32();
  out = m;
  return true;
}

}  // namespace tricopter::serial
