// SITL datagram encoding and validation (layout: sitl_protocol.hpp and
// firmware/README.md, "SITL protocol"). Every number goes through explicit
// little-endian byte writes and reads; no heap, no exceptions, no RTTI.
#include "protocol/sitl_protocol.hpp"

#include "protocol/byte_io.hpp"

#include <cstring>

namespace tricopter::sitl {
namespace {

constexpr std::uint8_t kMagic[4] = {0x54, 0x52, 0x49, 0x43};  // "TRIC"

// CRC-32 (IEEE 802.3, reflected polynomial 0xEDB88320) table, built at compile time.
constexpr std::array<std::uint32_t, 256> make_crc_table() {
  std::array<std::uint32_t, 256> table{};
  for (std::uint32_t i = 0; i < 256; ++i) {
    std::uint32_t c = i;
    for (int bit = 0; bit < 8; ++bit) c = (c & 1u) ? (0xEDB88320u ^ (c >> 1)) : (c >> 1);
    table[i] = c;
  }
  return table;
}
constexpr std::array<std::uint32_t, 256> kCrcTable = make_crc_table();
static_assert(kCrcTable[1] == 0x77073096u, "CRC-32 table");
static_assert(kCrcTable[255] == 0x2D02EF8Du, "CRC-32 table");

// Fixed payload size of a known type; false for an unknown type byte.
bool payload_size(std::uint8_t type, std::size_t& size) {
  switch (type) {
    case static_cast<std::uint8_t>(MessageType::kMeasurement): size = kMeasurementPayload; return true;
    case static_cast<std::uint8_t>(MessageType::kCommand): size = kCommandPayload; return true;
    case static_cast<std::uint8_t>(MessageType::kEnd): size = kEndPayload; return true;
    case static_cast<std::uint8_t>(MessageType::kReport): size = kReportPayload; return true;
    default: return false;
  }
}

using byte_io::Reader;
using byte_io::Writer;

void put_stats(Writer& w, const Stats& s) {
  w.f64(s.median);
  w.f64(s.p99);
  w.f64(s.max);
}

void get_stats(Reader& r, Stats& s) {
  s.median = r.f64();
  s.p99 = r.f64();
  s.max = r.f64();
}

// Header + payload (written by fill) + CRC. 0 if capacity is too small.
template <typename Fill>
std::size_t encode_datagram(const Header& h, MessageType type, std::size_t payload, std::uint8_t* buf,
                            std::size_t capacity, Fill fill) {
  const std::size_t total = kHeaderBytes + payload + kCrcBytes;
  if (buf == nullptr || capacity < total) return 0;
  Writer w(buf);
  for (std::uint8_t b : kMagic) w.u8(b);
  w.u8(kVersion);
  w.u8(static_cast<std::uint8_t>(type));
  w.u16(static_cast<std::uint16_t>(payload));
  w.u32(h.sequence);
  w.u64(h.timestamp_ns);
  fill(w);
  if (w.size() != kHeaderBytes + payload) return 0;  // unreachable: payload constants match the fields
  w.u32(crc32(buf, kHeaderBytes + payload));
  return w.size();
}

// decode_header() that also requires the type; h is written only on success.
Reject decode_typed(const std::uint8_t* buf, std::size_t size, MessageType want, Header& h) {
  Header tmp;
  const Reject r = decode_header(buf, size, tmp);
  if (r != Reject::kNone) return r;
  if (tmp.type != want) return Reject::kBadType;
  h = tmp;
  return Reject::kNone;
}

}  // namespace

const char* to_string(Reject r) {
  switch (r) {
    case Reject::kNone: return "none";
    case Reject::kTruncated: return "truncated";
    case Reject::kBadMagic: return "bad_magic";
    case Reject::kBadVersion: return "bad_version";
    case Reject::kBadType: return "bad_type";
    case Reject::kBadLength: return "bad_length";
    case Reject::kBadCrc: return "bad_crc";
    case Reject::kDuplicate: return "duplicate";
    case Reject::kStale: return "stale";
    case Reject::kCount: break;
  }
  return "unknown";
}

std::uint32_t crc32(const std::uint8_t* data, std::size_t size) {
  std::uint32_t c = 0xFFFFFFFFu;
  for (std::size_t i = 0; i < size; ++i) c = kCrcTable[(c ^ data[i]) & 0xFFu] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

std::size_t encode(const Header& h, const MeasurementMsg& m, std::uint8_t* buf, std::size_t capacity) {
  return encode_datagram(h, MessageType::kMeasurement, kMeasurementPayload, buf, capacity, [&m](Writer& w) {
    w.f64s(m.state);
    w.f64s(m.applied_input);
    for (const auto& node : m.preview_m) w.f64s(node);
  });
}

std::size_t encode(const Header& h, const CommandMsg& m, std::uint8_t* buf, std::size_t capacity) {
  return encode_datagram(h, MessageType::kCommand, kCommandPayload, buf, capacity, [&m](Writer& w) {
    w.u32(m.measurement_sequence);
    w.u8(static_cast<std::uint8_t>(m.mode));
    w.u8(m.estimator_running);
    w.u8(m.measurement_missing);
    w.u8(m.nmhe_status);
    w.u8(m.h_nmpc_status);
    w.u8(m.l_nmpc_status);
    w.u16(m.nmhe_qp_iterations);
    w.u16(m.h_nmpc_qp_iterations);
    w.u16(m.l_nmpc_qp_iterations);
    w.f64s(m.command);
    w.f64s(m.high_command);
    w.f64s(m.high_share);
    w.f64s(m.low_share);
    w.f64(m.low_tilt_rad);
    w.f64s(m.state_estimate);
    w.f64(m.KF_estimate);
    w.f64(m.Ktau_estimate);
    w.f64(m.nmhe_us);
    w.f64(m.h_nmpc_us);
    w.f64(m.allocation_us);
    w.f64(m.l_nmpc_us);
    w.f64(m.loop_us);
    w.f64(m.previous_latency_us);
    w.u32(m.health);
    w.u8(m.flight_mode);
    w.f64s(m.setpoint_m);
    w.f64(m.innovation);
  });
}

std::size_t encode(const Header& h, const EndMsg& /*m*/, std::uint8_t* buf, std::size_t capacity) {
  return encode_datagram(h, MessageType::kEnd, kEndPayload, buf, capacity, [](Writer&) {});
}

std::size_t encode(const Header& h, const ReportMsg& m, std::uint8_t* buf, std::size_t capacity) {
  return encode_datagram(h, MessageType::kReport, kReportPayload, buf, capacity, [&m](Writer& w) {
    w.u64(m.samples);
    w.u64(m.deadline_misses);
    w.u64(m.missing_measurements);
    w.u64(m.failsafe_entries);
    w.u64(m.solver_failures);
    w.u64(m.fallbacks);
    w.u64(m.packets_received);
    w.u64(m.packets_rejected);
    for (std::uint64_t c : m.rejected_by_reason) w.u64(c);
    put_stats(w, m.latency_us);
    put_stats(w, m.step_us);
    w.u64(m.rti_scheme);
  });
}

Reject decode_header(const std::uint8_t* buf, std::size_t size, Header& h) {
  if (buf == nullptr || size < kHeaderBytes + kCrcBytes) return Reject::kTruncated;
  for (std::size_t i = 0; i < sizeof kMagic; ++i)
    if (buf[i] != kMagic[i]) return Reject::kBadMagic;
  if (buf[4] != kVersion) return Reject::kBadVersion;
  std::size_t payload = 0;
  if (!payload_size(buf[5], payload)) return Reject::kBadType;
  const std::size_t length = static_cast<std::size_t>(buf[6]) | (static_cast<std::size_t>(buf[7]) << 8);
  if (length != payload) return Reject::kBadLength;
  const std::size_t total = kHeaderBytes + payload + kCrcBytes;
  if (size < total) return Reject::kTruncated;
  if (size > total) return Reject::kBadLength;
  Reader crc_reader(buf + kHeaderBytes + payload);
  if (crc_reader.u32() != crc32(buf, kHeaderBytes + payload)) return Reject::kBadCrc;
  Reader r(buf + 8);
  h.type = static_cast<MessageType>(buf[5]);
  h.sequence = r.u32();
  h.timestamp_ns = r.u64();
  return Reject::kNone;
}

Reject decode(const std::uint8_t* buf, std::size_t size, Header& h, MeasurementMsg& out) {
  const Reject rej = decode_typed(buf, size, MessageType::kMeasurement, h);
  if (rej != Reject::kNone) return rej;
  // Validated: size == header + payload + CRC, so every read below is in bounds.
  Reader r(buf + kHeaderBytes);
  r.f64s(out.state);
  r.f64s(out.applied_input);
  for (auto& node : out.preview_m) r.f64s(node);
  return Reject::kNone;
}

Reject decode(const std::uint8_t* buf, std::size_t size, Header& h, CommandMsg& out) {
  const Reject rej = decode_typed(buf, size, MessageType::kCommand, h);
  if (rej != Reject::kNone) return rej;
  Reader r(buf + kHeaderBytes);
  out.measurement_sequence = r.u32();
  out.mode = static_cast<Mode>(r.u8());  // carried as sent, unknown values included
  out.estimator_running = r.u8();
  out.measurement_missing = r.u8();
  out.nmhe_status = r.u8();
  out.h_nmpc_status = r.u8();
  out.l_nmpc_status = r.u8();
  out.nmhe_qp_iterations = r.u16();
  out.h_nmpc_qp_iterations = r.u16();
  out.l_nmpc_qp_iterations = r.u16();
  r.f64s(out.command);
  r.f64s(out.high_command);
  r.f64s(out.high_share);
  r.f64s(out.low_share);
  out.low_tilt_rad = r.f64();
  r.f64s(out.state_estimate);
  out.KF_estimate = r.f64();
  out.Ktau_estimate = r.f64();
  out.nmhe_us = r.f64();
  out.h_nmpc_us = r.f64();
  out.allocation_us = r.f64();
  out.l_nmpc_us = r.f64();
  out.loop_us = r.f64();
  out.previous_latency_us = r.f64();
  out.health = r.u32();
  out.flight_mode = r.u8();
  r.f64s(out.setpoint_m);
  out.innovation = r.f64();
  return Reject::kNone;
}

Reject decode(const std::uint8_t* buf, std::size_t size, Header& h, EndMsg& /*out*/) {
  return decode_typed(buf, size, MessageType::kEnd, h);
}

Reject decode(const std::uint8_t* buf, std::size_t size, Header& h, ReportMsg& out) {
  const Reject rej = decode_typed(buf, size, MessageType::kReport, h);
  if (rej != Reject::kNone) return rej;
  Reader r(buf + kHeaderBytes);
  out.samples = r.u64();
  out.deadline_misses = r.u64();
  out.missing_measurements = r.u64();
  out.failsafe_entries = r.u64();
  out.solver_failures = r.u64();
  out.fallbacks = r.u64();
  out.packets_received = r.u64();
  out.packets_rejected = r.u64();
  for (std::uint64_t& c : out.rejected_by_reason) c = r.u64();
  get_stats(r, out.latency_us);
  get_stats(r, out.step_us);
  out.rti_scheme = r.u64();
  return Reject::kNone;
}

Reject SequenceFilter::check(std::uint32_t sequence) {
  if (has_last_) {
    if (sequence == last_) return Reject::kDuplicate;
    if (sequence < last_) return Reject::kStale;
  }
  has_last_ = true;
  last_ = sequence;
  return Reject::kNone;
}

}  // namespace tricopter::sitl
