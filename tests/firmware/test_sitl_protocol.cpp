// The SITL protocol (firmware/protocol/sitl_protocol.hpp): CRC-32 against its
// published check values, the byte layout against hand-built bytes, round trips
// of every message, each rejection reason from a crafted datagram, a seeded
// mutation loop, the sequence filter and the rejection counters.
#include "protocol/sitl_protocol.hpp"

#include "allocation_counter.hpp"

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <initializer_list>
#include <limits>
#include <memory>
#include <random>
#include <string>
#include <utility>
#include <vector>

namespace sitl = tricopter::sitl;
using sitl::Reject;
using Bytes = std::vector<std::uint8_t>;

namespace {

constexpr std::uint64_t kU64Max = std::numeric_limits<std::uint64_t>::max();
constexpr std::uint32_t kU32Max = std::numeric_limits<std::uint32_t>::max();
constexpr std::uint16_t kU16Max = std::numeric_limits<std::uint16_t>::max();

std::uint64_t bits_of(double v) {
  std::uint64_t b = 0;
  std::memcpy(&b, &v, sizeof b);
  return b;
}
double from_bits(std::uint64_t b) {
  double v = 0.0;
  std::memcpy(&v, &b, sizeof v);
  return v;
}

// Doubles that a value-based comparison or a careless conversion would lose.
const double kSpecial[] = {
    from_bits(0x7FF8000000000000ull),  // quiet NaN
    from_bits(0xFFF80000DEADBEEFull),  // negative quiet NaN with a payload
    from_bits(0x7FF0000000000001ull),  // signalling NaN
    std::numeric_limits<double>::infinity(),
    -std::numeric_limits<double>::infinity(),
    -0.0,
    std::numeric_limits<double>::denorm_min(),
    std::numeric_limits<double>::max(),
    -std::numeric_limits<double>::lowest() * 0.5,
    1.0 / 3.0,
};
constexpr int kSpecialCount = static_cast<int>(sizeof kSpecial / sizeof kSpecial[0]);

// A distinctive double for field number i: special values first, then
// distinct finite values whose bytes all differ from one field to the next.
double distinctive(int i) {
  if (i < kSpecialCount) return kSpecial[i];
  return -1234.5678 * (i + 1) + 1e-7 * i * i;
}

template <std::size_t N>
void fill(std::array<double, N>& a, int& i) {
  for (double& v : a) v = distinctive(i++);
}

template <std::size_t N>
void expect_bits_eq(const std::array<double, N>& a, const std::array<double, N>& b, const char* what) {
  for (std::size_t k = 0; k < N; ++k) EXPECT_EQ(bits_of(a[k]), bits_of(b[k])) << what << "[" << k << "]";
}

sitl::Header header_of(sitl::MessageType t, std::uint32_t seq, std::uint64_t ts) {
  sitl::Header h;
  h.type = t;
  h.sequence = seq;
  h.timestamp_ns = ts;
  return h;
}

sitl::MeasurementMsg sample_measurement() {
  sitl::MeasurementMsg m;
  int i = 0;
  fill(m.state, i);
  fill(m.applied_input, i);
  for (auto& node : m.preview_m) fill(node, i);
  return m;
}

sitl::CommandMsg sample_command() {
  sitl::CommandMsg m;
  m.measurement_sequence = kU32Max;
  m.mode = sitl::Mode::kFailsafeDescent;
  m.estimator_running = 1;
  m.measurement_missing = 0xFF;
  m.nmhe_status = 0x7E;
  m.h_nmpc_status = 0x81;
  m.l_nmpc_status = 3;
  m.nmhe_qp_iterations = kU16Max;
  m.h_nmpc_qp_iterations = 0x1234;
  m.l_nmpc_qp_iterations = 0xA5C3;
  int i = 0;
  fill(m.command, i);
  fill(m.high_command, i);
  fill(m.high_share, i);
  fill(m.low_share, i);
  m.low_tilt_rad = distinctive(i++);
  fill(m.state_estimate, i);
  m.KF_estimate = distinctive(i++);
  m.Ktau_estimate = distinctive(i++);
  m.nmhe_us = distinctive(i++);
  m.h_nmpc_us = distinctive(i++);
  m.allocation_us = distinctive(i++);
  m.l_nmpc_us = distinctive(i++);
  m.loop_us = distinctive(i++);
  m.previous_latency_us = distinctive(i++);
  m.health = 0x8001F00Du;
  m.flight_mode = 0xFE;
  fill(m.setpoint_m, i);
  m.innovation = distinctive(i++);
  return m;
}

sitl::ReportMsg sample_report() {
  sitl::ReportMsg m;
  m.samples = kU64Max;
  m.deadline_misses = 0x0102030405060708ull;
  m.missing_measurements = 0x8000000000000000ull;
  m.failsafe_entries = 1;
  m.solver_failures = 0xFEDCBA9876543210ull;
  m.fallbacks = 0x00000000FFFFFFFFull;
  m.packets_received = 0xFFFFFFFF00000000ull;
  m.packets_rejected = 42;
  for (std::size_t k = 0; k < m.rejected_by_reason.size(); ++k)
    m.rejected_by_reason[k] = kU64Max - 0x1111111111111111ull * k;
  m.latency_us = {distinctive(0), distinctive(1), distinctive(2)};
  m.step_us = {distinctive(3), distinctive(10), distinctive(11)};
  m.rti_scheme = 0x0A0B0C0D0E0F1011ull;
  return m;
}

template <typename Msg>
Bytes encode_bytes(const sitl::Header& h, const Msg& m) {
  Bytes out(sitl::kMaxDatagram + 16, 0xEE);
  const std::size_t n = sitl::encode(h, m, out.data(), out.size());
  out.resize(n);
  return out;
}

// Decodes from a heap block of exactly `d.size()` bytes, so a read past the
// end is an out-of-bounds access that sanitizers and valgrind would report.
template <typename Msg>
Reject decode_exact(const Bytes& d, sitl::Header& h, Msg& out) {
  std::unique_ptr<std::uint8_t[]> block(new std::uint8_t[d.size() ? d.size() : 1]);
  if (!d.empty()) std::memcpy(block.get(), d.data(), d.size());
  return sitl::decode(block.get(), d.size(), h, out);
}
Reject decode_header_exact(const Bytes& d, sitl::Header& h) {
  std::unique_ptr<std::uint8_t[]> block(new std::uint8_t[d.size() ? d.size() : 1]);
  if (!d.empty()) std::memcpy(block.get(), d.data(), d.size());
  return sitl::decode_header(block.get(), d.size(), h);
}

std::uint64_t read_le(const Bytes& d, std::size_t offset, int n) {
  std::uint64_t v = 0;
  for (int i = 0; i < n; ++i) v |= static_cast<std::uint64_t>(d.at(offset + i)) << (8 * i);
  return v;
}

// Rewrites the CRC after a deliberate edit, so that a later check is reached.
void fix_crc(Bytes& d) {
  if (d.size() < sitl::kCrcBytes) return;
  const std::size_t n = d.size() - sitl::kCrcBytes;
  const std::uint32_t c = sitl::crc32(d.data(), n);
  for (int i = 0; i < 4; ++i) d[n + i] = static_cast<std::uint8_t>(c >> (8 * i));
}

// One valid datagram of each type.
std::vector<Bytes> valid_datagrams() {
  return {
      encode_bytes(header_of(sitl::MessageType::kMeasurement, 7, 1000), sample_measurement()),
      encode_bytes(header_of(sitl::MessageType::kCommand, 8, 2000), sample_command()),
      encode_bytes(header_of(sitl::MessageType::kEnd, 9, 3000), sitl::EndMsg{}),
      encode_bytes(header_of(sitl::MessageType::kReport, 10, 4000), sample_report()),
  };
}

// Decodes with the decoder of the header's type and re-encodes what was read;
// empty if the datagram is refused.
Bytes decode_and_reencode(const Bytes& d) {
  sitl::Header h;
  if (decode_header_exact(d, h) != Reject::kNone) return {};
  switch (h.type) {
    case sitl::MessageType::kMeasurement: {
      sitl::MeasurementMsg m;
      if (decode_exact(d, h, m) != Reject::kNone) return {};
      return encode_bytes(h, m);
    }
    case sitl::MessageType::kCommand: {
      sitl::CommandMsg m;
      if (decode_exact(d, h, m) != Reject::kNone) return {};
      return encode_bytes(h, m);
    }
    case sitl::MessageType::kEnd: {
      sitl::EndMsg m;
      if (decode_exact(d, h, m) != Reject::kNone) return {};
      return encode_bytes(h, m);
    }
    case sitl::MessageType::kReport: {
      sitl::ReportMsg m;
      if (decode_exact(d, h, m) != Reject::kNone) return {};
      return encode_bytes(h, m);
    }
  }
  ADD_FAILURE() << "decode_header accepted an unknown type " << static_cast<int>(h.type);
  return {};
}

// The verdict of all four typed decoders on d: the reason from the one of the
// header's type, and each other one must say kBadType or the same reason.
Reject typed_verdict(const Bytes& d) {
  sitl::Header h;
  sitl::MeasurementMsg mm;
  sitl::CommandMsg cm;
  sitl::EndMsg em;
  sitl::ReportMsg rm;
  const Reject r[4] = {decode_exact(d, h, mm), decode_exact(d, h, cm), decode_exact(d, h, em),
                       decode_exact(d, h, rm)};
  int accepted = 0;
  Reject first_non_type = Reject::kBadType;
  for (Reject x : r) {
    if (x == Reject::kNone) ++accepted;
    if (x != Reject::kBadType && first_non_type == Reject::kBadType) first_non_type = x;
  }
  EXPECT_LE(accepted, 1) << "more than one typed decoder accepted one datagram";
  for (Reject x : r) {
    if (x != Reject::kBadType && x != Reject::kNone) {
      EXPECT_EQ(x, first_non_type);
    }
  }
  return first_non_type;
}

}  // namespace

// ---------------------------------------------------------------- CRC-32

TEST(SitlCrc32, CheckValue) {
  const char* s = "123456789";
  EXPECT_EQ(sitl::crc32(reinterpret_cast<const std::uint8_t*>(s), 9), 0xCBF43926u);
}

TEST(SitlCrc32, OtherKnownVectors) {
  const std::uint8_t none[1] = {0};
  EXPECT_EQ(sitl::crc32(none, 0), 0x00000000u);
  const std::uint8_t a[1] = {'a'};
  EXPECT_EQ(sitl::crc32(a, 1), 0xE8B7BE43u);
  const std::string fox = "The quick brown fox jumps over the lazy dog";
  EXPECT_EQ(sitl::crc32(reinterpret_cast<const std::uint8_t*>(fox.data()), fox.size()), 0x414FA339u);
  const std::uint8_t zeros[32] = {};
  EXPECT_EQ(sitl::crc32(zeros, sizeof zeros), 0x190A55ADu);
}

// ---------------------------------------------------------------- names and sizes

TEST(SitlProtocol, RejectNames) {
  EXPECT_STREQ(sitl::to_string(Reject::kNone), "none");
  EXPECT_STREQ(sitl::to_string(Reject::kTruncated), "truncated");
  EXPECT_STREQ(sitl::to_string(Reject::kBadMagic), "bad_magic");
  EXPECT_STREQ(sitl::to_string(Reject::kBadVersion), "bad_version");
  EXPECT_STREQ(sitl::to_string(Reject::kBadType), "bad_type");
  EXPECT_STREQ(sitl::to_string(Reject::kBadLength), "bad_length");
  EXPECT_STREQ(sitl::to_string(Reject::kBadCrc), "bad_crc");
  EXPECT_STREQ(sitl::to_string(Reject::kDuplicate), "duplicate");
  EXPECT_STREQ(sitl::to_string(Reject::kStale), "stale");
  EXPECT_STREQ(sitl::to_string(static_cast<Reject>(200)), "unknown");
}

TEST(SitlProtocol, PayloadSizesAgreeWithTheEncoder) {
  const std::size_t frame = sitl::kHeaderBytes + sitl::kCrcBytes;
  const auto d = valid_datagrams();
  EXPECT_EQ(d[0].size() - frame, sitl::kMeasurementPayload);
  EXPECT_EQ(d[1].size() - frame, sitl::kCommandPayload);
  EXPECT_EQ(d[2].size() - frame, sitl::kEndPayload);
  EXPECT_EQ(d[3].size() - frame, sitl::kReportPayload);
  // The sizes counted by hand from the fields (see firmware/README.md).
  EXPECT_EQ(sitl::kHeaderBytes, 20u);
  EXPECT_EQ(sitl::kCrcBytes, 4u);
  EXPECT_EQ(sitl::kMeasurementPayload, 872u);
  EXPECT_EQ(sitl::kCommandPayload, 333u);
  EXPECT_EQ(sitl::kEndPayload, 0u);
  EXPECT_EQ(sitl::kReportPayload, 184u);
  EXPECT_EQ(sitl::kMaxDatagram, 896u);
  for (const Bytes& b : d) EXPECT_LE(b.size(), sitl::kMaxDatagram);
}

// ---------------------------------------------------------------- byte layout

TEST(SitlLayout, MeasurementBytesByHand) {
  sitl::MeasurementMsg m;
  m.state[0] = 1.0;           // 0x3FF0000000000000
  m.state[1] = -2.5;          // 0xC004000000000000
  m.applied_input[0] = 0.5;   // 0x3FE0000000000000
  m.preview_m[30][2] = -0.0;  // 0x8000000000000000, the last payload field
  const Bytes d = encode_bytes(header_of(sitl::MessageType::kMeasurement, 0x01020304u, 0x1122334455667788ull), m);
  ASSERT_EQ(d.size(), 896u);
  const Bytes expected_head = {
      0x54, 0x52, 0x49, 0x43,                          // "TRIC"
      0x02,                                            // version
      0x01,                                            // type: measurement
      0x68, 0x03,                                      // payload length 872
      0x04, 0x03, 0x02, 0x01,                          // sequence
      0x88, 0x77, 0x66, 0x55, 0x44, 0x33, 0x22, 0x11,  // timestamp [ns]
      0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xF0, 0x3F,  // state[0] = 1.0
      0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x04, 0xC0,  // state[1] = -2.5
  };
  EXPECT_EQ(Bytes(d.begin(), d.begin() + expected_head.size()), expected_head);
  // state[2..11] are zero, applied_input[0] sits right after the 12 states.
  for (std::size_t i = 36; i < 116; ++i) EXPECT_EQ(d[i], 0) << "byte " << i;
  const Bytes half = {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0xE0, 0x3F};
  EXPECT_EQ(Bytes(d.begin() + 116, d.begin() + 124), half);
  // The last field ends where the CRC begins.
  const Bytes minus_zero = {0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80};
  EXPECT_EQ(Bytes(d.begin() + 884, d.begin() + 892), minus_zero);
  // CRC of bytes [0, 892), little-endian.
  EXPECT_EQ(read_le(d, 892, 4), sitl::crc32(d.data(), 892));
}

TEST(SitlLayout, CommandFieldOffsets) {
  sitl::CommandMsg m;
  m.measurement_sequence = 0xA1B2C3D4u;
  m.mode = sitl::Mode::kIdle;
  m.estimator_running = 0x11;
  m.measurement_missing = 0x22;
  m.nmhe_status = 0x33;
  m.h_nmpc_status = 0x44;
  m.l_nmpc_status = 0x55;
  m.nmhe_qp_iterations = 0x6677;
  m.h_nmpc_qp_iterations = 0x8899;
  m.l_nmpc_qp_iterations = 0xAABB;
  m.command[0] = 1.0;
  m.previous_latency_us = 2.0;  // 0x4000000000000000
  m.health = 0x0A0B0C0Du;
  m.flight_mode = 0x03;
  m.setpoint_m[0] = 1.0;
  m.innovation = -0.0;  // 0x8000000000000000, the last field
  const Bytes d = encode_bytes(header_of(sitl::MessageType::kCommand, 1, 2), m);
  ASSERT_EQ(d.size(), 357u);
  EXPECT_EQ(d[5], 2);
  EXPECT_EQ(read_le(d, 6, 2), 333u);
  const Bytes expected = {0xD4, 0xC3, 0xB2, 0xA1, 0x03, 0x11, 0x22, 0x33, 0x44, 0x55,
                          0x77, 0x66, 0x99, 0x88, 0xBB, 0xAA, 0x00, 0x00, 0x00, 0x00,
                          0x00, 0x00, 0xF0, 0x3F};
  EXPECT_EQ(Bytes(d.begin() + 20, d.begin() + 44), expected);
  EXPECT_EQ(read_le(d, 308, 8), 0x4000000000000000ull);
  EXPECT_EQ(read_le(d, 316, 4), 0x0A0B0C0Du);
  EXPECT_EQ(d[320], 0x03);
  EXPECT_EQ(read_le(d, 321, 8), 0x3FF0000000000000ull);
  EXPECT_EQ(read_le(d, 345, 8), 0x8000000000000000ull);
  EXPECT_EQ(read_le(d, 353, 4), sitl::crc32(d.data(), 353));
}

TEST(SitlLayout, ReportAndEndFieldOffsets) {
  sitl::ReportMsg m;
  m.samples = 0x0807060504030201ull;
  m.packets_rejected = 0xF0;
  m.rejected_by_reason[0] = 0xA0;  // truncated
  m.rejected_by_reason[7] = 0xA7;  // stale
  m.latency_us.median = 1.0;
  m.step_us.max = -2.0;  // 0xC000000000000000
  m.rti_scheme = 1;      // the last field
  const Bytes d = encode_bytes(header_of(sitl::MessageType::kReport, 1, 2), m);
  ASSERT_EQ(d.size(), 208u);
  EXPECT_EQ(d[5], 4);
  EXPECT_EQ(read_le(d, 6, 2), 184u);
  EXPECT_EQ(read_le(d, 20, 8), 0x0807060504030201ull);
  EXPECT_EQ(read_le(d, 76, 8), 0xF0u);
  EXPECT_EQ(read_le(d, 84, 8), 0xA0u);
  EXPECT_EQ(read_le(d, 140, 8), 0xA7u);
  EXPECT_EQ(read_le(d, 148, 8), 0x3FF0000000000000ull);
  EXPECT_EQ(read_le(d, 188, 8), 0xC000000000000000ull);
  EXPECT_EQ(read_le(d, 196, 8), 1u);
  EXPECT_EQ(read_le(d, 204, 4), sitl::crc32(d.data(), 204));

  const Bytes e = encode_bytes(header_of(sitl::MessageType::kEnd, 5, 6), sitl::EndMsg{});
  ASSERT_EQ(e.size(), 24u);
  EXPECT_EQ(e[5], 3);
  EXPECT_EQ(read_le(e, 6, 2), 0u);
  EXPECT_EQ(read_le(e, 20, 4), sitl::crc32(e.data(), 20));
}

TEST(SitlLayout, TheTypeByteIsTheMessagesNotTheHeaders) {
  // Header::type is not consulted by encode(): the overload decides.
  const Bytes d = encode_bytes(header_of(sitl::MessageType::kMeasurement, 1, 2), sample_command());
  ASSERT_EQ(d.size(), 357u);
  EXPECT_EQ(d[5], static_cast<std::uint8_t>(sitl::MessageType::kCommand));
  sitl::Header h;
  sitl::CommandMsg c;
  EXPECT_EQ(decode_exact(d, h, c), Reject::kNone);
  EXPECT_EQ(h.type, sitl::MessageType::kCommand);
}

// ---------------------------------------------------------------- round trips

TEST(SitlRoundTrip, Measurement) {
  const sitl::MeasurementMsg m = sample_measurement();
  const Bytes d = encode_bytes(header_of(sitl::MessageType::kMeasurement, kU32Max, kU64Max), m);
  sitl::Header h;
  sitl::MeasurementMsg out;
  ASSERT_EQ(decode_exact(d, h, out), Reject::kNone);
  EXPECT_EQ(h.type, sitl::MessageType::kMeasurement);
  EXPECT_EQ(h.sequence, kU32Max);
  EXPECT_EQ(h.timestamp_ns, kU64Max);
  expect_bits_eq(out.state, m.state, "state");
  expect_bits_eq(out.applied_input, m.applied_input, "applied_input");
  for (int k = 0; k < sitl::kPreviewNodes; ++k) expect_bits_eq(out.preview_m[k], m.preview_m[k], "preview_m");
  EXPECT_EQ(encode_bytes(h, out), d);
}

TEST(SitlRoundTrip, Command) {
  const sitl::CommandMsg m = sample_command();
  const Bytes d = encode_bytes(header_of(sitl::MessageType::kCommand, 0x89ABCDEFu, 0x8000000000000001ull), m);
  sitl::Header h;
  sitl::CommandMsg out;
  ASSERT_EQ(decode_exact(d, h, out), Reject::kNone);
  EXPECT_EQ(h.type, sitl::MessageType::kCommand);
  EXPECT_EQ(h.sequence, 0x89ABCDEFu);
  EXPECT_EQ(h.timestamp_ns, 0x8000000000000001ull);
  EXPECT_EQ(out.measurement_sequence, m.measurement_sequence);
  EXPECT_EQ(out.mode, m.mode);
  EXPECT_EQ(out.estimator_running, m.estimator_running);
  EXPECT_EQ(out.measurement_missing, m.measurement_missing);
  EXPECT_EQ(out.nmhe_status, m.nmhe_status);
  EXPECT_EQ(out.h_nmpc_status, m.h_nmpc_status);
  EXPECT_EQ(out.l_nmpc_status, m.l_nmpc_status);
  EXPECT_EQ(out.nmhe_qp_iterations, m.nmhe_qp_iterations);
  EXPECT_EQ(out.h_nmpc_qp_iterations, m.h_nmpc_qp_iterations);
  EXPECT_EQ(out.l_nmpc_qp_iterations, m.l_nmpc_qp_iterations);
  expect_bits_eq(out.command, m.command, "command");
  expect_bits_eq(out.high_command, m.high_command, "high_command");
  expect_bits_eq(out.high_share, m.high_share, "high_share");
  expect_bits_eq(out.low_share, m.low_share, "low_share");
  EXPECT_EQ(bits_of(out.low_tilt_rad), bits_of(m.low_tilt_rad));
  expect_bits_eq(out.state_estimate, m.state_estimate, "state_estimate");
  EXPECT_EQ(bits_of(out.KF_estimate), bits_of(m.KF_estimate));
  EXPECT_EQ(bits_of(out.Ktau_estimate), bits_of(m.Ktau_estimate));
  EXPECT_EQ(bits_of(out.nmhe_us), bits_of(m.nmhe_us));
  EXPECT_EQ(bits_of(out.h_nmpc_us), bits_of(m.h_nmpc_us));
  EXPECT_EQ(bits_of(out.allocation_us), bits_of(m.allocation_us));
  EXPECT_EQ(bits_of(out.l_nmpc_us), bits_of(m.l_nmpc_us));
  EXPECT_EQ(bits_of(out.loop_us), bits_of(m.loop_us));
  EXPECT_EQ(bits_of(out.previous_latency_us), bits_of(m.previous_latency_us));
  EXPECT_EQ(out.health, m.health);
  EXPECT_EQ(out.flight_mode, m.flight_mode);
  expect_bits_eq(out.setpoint_m, m.setpoint_m, "setpoint_m");
  EXPECT_EQ(bits_of(out.innovation), bits_of(m.innovation));
  EXPECT_EQ(encode_bytes(h, out), d);
}

TEST(SitlRoundTrip, CommandKeepsEveryModeByte) {
  for (int v = 0; v < 256; ++v) {
    sitl::CommandMsg m;
    m.mode = static_cast<sitl::Mode>(v);
    const Bytes d = encode_bytes(header_of(sitl::MessageType::kCommand, 1, 1), m);
    sitl::Header h;
    sitl::CommandMsg out;
    ASSERT_EQ(decode_exact(d, h, out), Reject::kNone);
    EXPECT_EQ(static_cast<int>(out.mode), v);
  }
}

TEST(SitlRoundTrip, End) {
  const Bytes d = encode_bytes(header_of(sitl::MessageType::kEnd, 0, 0), sitl::EndMsg{});
  sitl::Header h = header_of(sitl::MessageType::kReport, 99, 99);
  sitl::EndMsg out;
  ASSERT_EQ(decode_exact(d, h, out), Reject::kNone);
  EXPECT_EQ(h.type, sitl::MessageType::kEnd);
  EXPECT_EQ(h.sequence, 0u);
  EXPECT_EQ(h.timestamp_ns, 0u);
  EXPECT_EQ(encode_bytes(h, out), d);
}

TEST(SitlRoundTrip, Report) {
  const sitl::ReportMsg m = sample_report();
  const Bytes d = encode_bytes(header_of(sitl::MessageType::kReport, 123456789u, 987654321012345ull), m);
  sitl::Header h;
  sitl::ReportMsg out;
  ASSERT_EQ(decode_exact(d, h, out), Reject::kNone);
  EXPECT_EQ(h.type, sitl::MessageType::kReport);
  EXPECT_EQ(h.sequence, 123456789u);
  EXPECT_EQ(h.timestamp_ns, 987654321012345ull);
  EXPECT_EQ(out.samples, m.samples);
  EXPECT_EQ(out.deadline_misses, m.deadline_misses);
  EXPECT_EQ(out.missing_measurements, m.missing_measurements);
  EXPECT_EQ(out.failsafe_entries, m.failsafe_entries);
  EXPECT_EQ(out.solver_failures, m.solver_failures);
  EXPECT_EQ(out.fallbacks, m.fallbacks);
  EXPECT_EQ(out.packets_received, m.packets_received);
  EXPECT_EQ(out.packets_rejected, m.packets_rejected);
  EXPECT_EQ(out.rejected_by_reason, m.rejected_by_reason);
  EXPECT_EQ(bits_of(out.latency_us.median), bits_of(m.latency_us.median));
  EXPECT_EQ(bits_of(out.latency_us.p99), bits_of(m.latency_us.p99));
  EXPECT_EQ(bits_of(out.latency_us.max), bits_of(m.latency_us.max));
  EXPECT_EQ(bits_of(out.step_us.median), bits_of(m.step_us.median));
  EXPECT_EQ(bits_of(out.step_us.p99), bits_of(m.step_us.p99));
  EXPECT_EQ(bits_of(out.step_us.max), bits_of(m.step_us.max));
  EXPECT_EQ(out.rti_scheme, m.rti_scheme);
  EXPECT_EQ(encode_bytes(h, out), d);
}

TEST(SitlRoundTrip, DecodeHeaderAlone) {
  for (const Bytes& d : valid_datagrams()) {
    sitl::Header h;
    ASSERT_EQ(decode_header_exact(d, h), Reject::kNone);
    EXPECT_EQ(static_cast<std::uint8_t>(h.type), d[5]);
    EXPECT_EQ(h.sequence, read_le(d, 8, 4));
    EXPECT_EQ(h.timestamp_ns, read_le(d, 12, 8));
  }
}

// ---------------------------------------------------------------- encode limits

TEST(SitlEncode, ReturnsZeroForTooSmallABuffer) {
  const sitl::Header h = header_of(sitl::MessageType::kMeasurement, 1, 2);
  std::uint8_t buf[sitl::kMaxDatagram];
  std::memset(buf, 0xAA, sizeof buf);
  EXPECT_EQ(sitl::encode(h, sample_measurement(), buf, sitl::kMaxDatagram - 1), 0u);
  EXPECT_EQ(sitl::encode(h, sample_command(), buf, 356), 0u);
  EXPECT_EQ(sitl::encode(h, sitl::EndMsg{}, buf, 23), 0u);
  EXPECT_EQ(sitl::encode(h, sample_report(), buf, 199), 0u);
  EXPECT_EQ(sitl::encode(h, sitl::EndMsg{}, buf, 0), 0u);
  EXPECT_EQ(sitl::encode(h, sitl::EndMsg{}, nullptr, 1000), 0u);
  for (std::uint8_t b : buf) ASSERT_EQ(b, 0xAA) << "a refused encode wrote into the buffer";
  // Exactly enough is enough.
  EXPECT_EQ(sitl::encode(h, sample_measurement(), buf, sitl::kMaxDatagram), 896u);
  EXPECT_EQ(sitl::encode(h, sample_command(), buf, 357), 357u);
  EXPECT_EQ(sitl::encode(h, sitl::EndMsg{}, buf, 24), 24u);
  EXPECT_EQ(sitl::encode(h, sample_report(), buf, 208), 208u);
}

TEST(SitlEncode, NeitherEncodeNorDecodeAllocates) {
  std::uint8_t buf[sitl::kMaxDatagram];
  const sitl::MeasurementMsg mm = sample_measurement();
  const sitl::CommandMsg cm = sample_command();
  const sitl::ReportMsg rm = sample_report();
  sitl::MeasurementMsg mo;
  sitl::CommandMsg co;
  sitl::EndMsg eo;
  sitl::ReportMsg ro;
  sitl::Header h = header_of(sitl::MessageType::kMeasurement, 1, 2);
  nmpc::test::AllocationScope scope;
  std::size_t n = sitl::encode(h, mm, buf, sizeof buf);
  EXPECT_EQ(sitl::decode(buf, n, h, mo), Reject::kNone);
  EXPECT_EQ(sitl::decode(buf, n - 1, h, mo), Reject::kTruncated);
  n = sitl::encode(h, cm, buf, sizeof buf);
  EXPECT_EQ(sitl::decode(buf, n, h, co), Reject::kNone);
  EXPECT_EQ(sitl::decode(buf, n, h, mo), Reject::kBadType);
  n = sitl::encode(h, sitl::EndMsg{}, buf, sizeof buf);
  EXPECT_EQ(sitl::decode(buf, n, h, eo), Reject::kNone);
  n = sitl::encode(h, rm, buf, sizeof buf);
  EXPECT_EQ(sitl::decode(buf, n, h, ro), Reject::kNone);
  EXPECT_EQ(sitl::decode_header(buf, n, h), Reject::kNone);
  EXPECT_EQ(scope.count(), 0u);
}

// ---------------------------------------------------------------- rejections

TEST(SitlReject, EveryTruncationOfEveryType) {
  for (const Bytes& d : valid_datagrams()) {
    for (std::size_t len = 0; len < d.size(); ++len) {
      const Bytes cut(d.begin(), d.begin() + len);
      sitl::Header h;
      EXPECT_EQ(decode_header_exact(cut, h), Reject::kTruncated) << "type " << int(d[5]) << " length " << len;
      EXPECT_EQ(typed_verdict(cut), Reject::kTruncated) << "type " << int(d[5]) << " length " << len;
    }
  }
}

TEST(SitlReject, BadMagic) {
  for (const Bytes& d : valid_datagrams()) {
    for (int i = 0; i < 4; ++i) {
      Bytes b = d;
      b[i] ^= 0x20;  // "tRIC", "TrIC", ...
      fix_crc(b);
      EXPECT_EQ(typed_verdict(b), Reject::kBadMagic) << "byte " << i;
    }
  }
}

TEST(SitlReject, BadVersion) {
  for (const Bytes& d : valid_datagrams()) {
    for (std::uint8_t v : {0, 1, 3, 255}) {  // 1: the layout before the health word
      Bytes b = d;
      b[4] = v;
      fix_crc(b);
      EXPECT_EQ(typed_verdict(b), Reject::kBadVersion) << "version " << int(v);
    }
  }
}

TEST(SitlReject, UnknownType) {
  for (const Bytes& d : valid_datagrams()) {
    for (std::uint8_t t : {0, 5, 9, 255}) {
      Bytes b = d;
      b[5] = t;
      fix_crc(b);
      sitl::Header h;
      EXPECT_EQ(decode_header_exact(b, h), Reject::kBadType) << "type " << int(t);
      EXPECT_EQ(typed_verdict(b), Reject::kBadType) << "type " << int(t);
    }
  }
}

TEST(SitlReject, LengthFieldOffByOne) {
  for (const Bytes& d : valid_datagrams()) {
    const std::uint64_t n = read_le(d, 6, 2);
    for (std::uint64_t wrong : {n + 1, n - 1, n + 256}) {
      Bytes b = d;
      b[6] = static_cast<std::uint8_t>(wrong);
      b[7] = static_cast<std::uint8_t>(wrong >> 8);
      fix_crc(b);
      EXPECT_EQ(typed_verdict(b), Reject::kBadLength) << "type " << int(d[5]) << " length field " << wrong;
    }
  }
}

TEST(SitlReject, LengthOfAnotherType) {
  // A command's length field on a measurement, with the datagram sized to match.
  Bytes b = valid_datagrams()[0];
  b[6] = static_cast<std::uint8_t>(sitl::kCommandPayload);
  b[7] = static_cast<std::uint8_t>(sitl::kCommandPayload >> 8);
  b.resize(sitl::kHeaderBytes + sitl::kCommandPayload + sitl::kCrcBytes);
  fix_crc(b);
  EXPECT_EQ(typed_verdict(b), Reject::kBadLength);
}

TEST(SitlReject, TrailingBytes) {
  for (const Bytes& d : valid_datagrams()) {
    for (std::size_t extra : {1u, 4u, 100u}) {
      Bytes b = d;
      b.insert(b.end(), extra, 0x00);
      EXPECT_EQ(typed_verdict(b), Reject::kBadLength) << "type " << int(d[5]) << " +" << extra;
      fix_crc(b);  // even with a CRC over everything but the last 4 bytes
      EXPECT_EQ(typed_verdict(b), Reject::kBadLength) << "type " << int(d[5]) << " +" << extra;
    }
  }
}

TEST(SitlReject, FlippedBits) {
  for (const Bytes& d : valid_datagrams()) {
    // Every bit of the sequence, timestamp, payload and CRC.
    for (std::size_t i = 8; i < d.size(); ++i) {
      for (int bit = 0; bit < 8; ++bit) {
        Bytes b = d;
        b[i] = static_cast<std::uint8_t>(b[i] ^ (1u << bit));
        ASSERT_EQ(typed_verdict(b), Reject::kBadCrc) << "type " << int(d[5]) << " byte " << i << " bit " << bit;
      }
    }
  }
}

TEST(SitlReject, TypedDecodeOfTheWrongType) {
  const auto d = valid_datagrams();
  sitl::Header h;
  sitl::MeasurementMsg mm;
  sitl::CommandMsg cm;
  sitl::EndMsg em;
  sitl::ReportMsg rm;
  for (std::size_t k = 0; k < d.size(); ++k) {
    EXPECT_EQ(decode_exact(d[k], h, mm), k == 0 ? Reject::kNone : Reject::kBadType) << k;
    EXPECT_EQ(decode_exact(d[k], h, cm), k == 1 ? Reject::kNone : Reject::kBadType) << k;
    EXPECT_EQ(decode_exact(d[k], h, em), k == 2 ? Reject::kNone : Reject::kBadType) << k;
    EXPECT_EQ(decode_exact(d[k], h, rm), k == 3 ? Reject::kNone : Reject::kBadType) << k;
  }
}

TEST(SitlReject, ValidationOrder) {
  const Bytes m = valid_datagrams()[0];
  auto with = [&m](std::initializer_list<std::pair<std::size_t, std::uint8_t>> edits, std::size_t size) {
    Bytes b = m;
    for (const auto& e : edits) b.at(e.first) = e.second;
    b.resize(size);
    return typed_verdict(b);
  };
  const std::size_t full = m.size();
  // Short of header + CRC beats everything, bad magic included.
  EXPECT_EQ(with({{0, 'X'}, {4, 7}}, 23), Reject::kTruncated);
  // Magic before version, version before type, type before length.
  EXPECT_EQ(with({{0, 'X'}, {4, 7}, {5, 9}, {6, 0}}, full), Reject::kBadMagic);
  EXPECT_EQ(with({{4, 7}, {5, 9}, {6, 0}}, full), Reject::kBadVersion);
  EXPECT_EQ(with({{5, 9}, {6, 0}}, full), Reject::kBadType);
  // Length field before the datagram's size: a wrong field on a short datagram.
  EXPECT_EQ(with({{6, 0}}, 100), Reject::kBadLength);
  // Size before CRC (the CRC is wrong too in both).
  EXPECT_EQ(with({{21, 0xFF}}, full - 1), Reject::kTruncated);
  EXPECT_EQ(with({{21, 0xFF}}, full + 1), Reject::kBadLength);
  // The CRC last.
  EXPECT_EQ(with({{21, 0xFF}}, full), Reject::kBadCrc);
}

TEST(SitlReject, NothingOfARefusedDatagramReachesTheCaller) {
  const sitl::Header h0 = header_of(sitl::MessageType::kReport, 4242, 777);
  const sitl::MeasurementMsg sentinel = [] {
    sitl::MeasurementMsg s;
    s.state.fill(-99.0);
    s.preview_m[30][2] = 55.0;
    return s;
  }();
  const Bytes sentinel_bytes = encode_bytes(h0, sentinel);
  Bytes bad = valid_datagrams()[0];
  bad[100] ^= 1;  // bad CRC: every other check passed, the payload was in reach
  sitl::Header h = h0;
  sitl::MeasurementMsg out = sentinel;
  EXPECT_EQ(decode_exact(bad, h, out), Reject::kBadCrc);
  EXPECT_EQ(encode_bytes(h, out), sentinel_bytes);
  EXPECT_EQ(h.sequence, 4242u);
  EXPECT_EQ(h.timestamp_ns, 777u);
  EXPECT_EQ(h.type, sitl::MessageType::kReport);
  EXPECT_EQ(decode_header_exact(bad, h), Reject::kBadCrc);
  EXPECT_EQ(h.sequence, 4242u);
  // Wrong type: the header was fine but is not handed out either.
  const Bytes command = valid_datagrams()[1];
  EXPECT_EQ(decode_exact(command, h, out), Reject::kBadType);
  EXPECT_EQ(h.sequence, 4242u);
  EXPECT_EQ(h.timestamp_ns, 777u);
  EXPECT_EQ(encode_bytes(h, out), sentinel_bytes);
}

TEST(SitlReject, NullBufferIsTruncated) {
  sitl::Header h;
  sitl::EndMsg e;
  EXPECT_EQ(sitl::decode_header(nullptr, 0, h), Reject::kTruncated);
  EXPECT_EQ(sitl::decode(nullptr, 0, h, e), Reject::kTruncated);
}

// ---------------------------------------------------------------- mutations

TEST(SitlMutation, RandomMutationsNeverCrashAndAcceptedOnesReencodeExactly) {
  const auto valid = valid_datagrams();
  std::mt19937 rng(20180705u);
  auto uniform = [&rng](std::size_t lo, std::size_t hi) {  // [lo, hi]
    return lo + static_cast<std::size_t>(rng() % (hi - lo + 1));
  };
  int accepted = 0, accepted_after_crc_fix = 0, single_flips = 0;
  for (int iter = 0; iter < 20000; ++iter) {
    Bytes b = valid[uniform(0, valid.size() - 1)];
    const std::size_t kind = uniform(0, 4);
    bool single_flip = false;
    switch (kind) {
      case 0: {  // one byte changed: CRC-32 detects every burst of up to 32 bits
        const std::size_t i = uniform(0, b.size() - 1);
        b[i] = static_cast<std::uint8_t>(b[i] ^ uniform(1, 255));
        single_flip = true;
        break;
      }
      case 1: {  // several bytes changed
        const std::size_t n = uniform(2, 16);
        for (std::size_t k = 0; k < n; ++k) b[uniform(0, b.size() - 1)] = static_cast<std::uint8_t>(rng());
        break;
      }
      case 2:  // truncated anywhere
        b.resize(uniform(0, b.size() - 1));
        break;
      case 3: {  // extended by random bytes
        const std::size_t n = uniform(1, 32);
        for (std::size_t k = 0; k < n; ++k) b.push_back(static_cast<std::uint8_t>(rng()));
        if (rng() % 2) fix_crc(b);
        break;
      }
      case 4: {  // payload or header bytes changed and the CRC made consistent again
        const std::size_t n = uniform(1, 8);
        for (std::size_t k = 0; k < n; ++k) {
          // Mostly past the magic/version/type/length, so that some get accepted.
          const std::size_t lo = (rng() % 8 == 0) ? 0 : 8;
          const std::size_t i = uniform(lo, b.size() - sitl::kCrcBytes - 1);
          b[i] = static_cast<std::uint8_t>(rng());
        }
        fix_crc(b);
        break;
      }
    }
    const Reject v = typed_verdict(b);
    sitl::Header h;
    EXPECT_EQ(decode_header_exact(b, h), v) << "decode_header and the typed decoders disagree, iteration " << iter;
    if (single_flip) {
      ++single_flips;
      ASSERT_NE(v, Reject::kNone) << "a single changed byte was accepted, iteration " << iter;
    }
    if (v == Reject::kNone) {
      ++accepted;
      if (kind == 4) ++accepted_after_crc_fix;
      const Bytes again = decode_and_reencode(b);
      ASSERT_EQ(again, b) << "accepted datagram does not re-encode to the same bytes, iteration " << iter;
    } else {
      EXPECT_TRUE(decode_and_reencode(b).empty());
    }
  }
  // The loop must have exercised the accepting path and the single-flip check.
  EXPECT_GT(accepted_after_crc_fix, 1000);
  EXPECT_GT(single_flips, 1000);
  EXPECT_GE(accepted, accepted_after_crc_fix);
}

// ---------------------------------------------------------------- sequence filter

TEST(SitlSequenceFilter, IncreasingDuplicateStale) {
  sitl::SequenceFilter f;
  EXPECT_EQ(f.check(5), Reject::kNone);  // the first, whatever it is
  EXPECT_EQ(f.check(5), Reject::kDuplicate);
  EXPECT_EQ(f.check(4), Reject::kStale);
  EXPECT_EQ(f.check(0), Reject::kStale);
  EXPECT_EQ(f.check(6), Reject::kNone);
  EXPECT_EQ(f.check(100), Reject::kNone);  // gaps are fine
  EXPECT_EQ(f.check(99), Reject::kStale);  // refused numbers are not remembered
  EXPECT_EQ(f.check(100), Reject::kDuplicate);
  EXPECT_EQ(f.check(101), Reject::kNone);
  EXPECT_EQ(f.check(kU32Max), Reject::kNone);
  EXPECT_EQ(f.check(0), Reject::kStale);  // no wrap-around
  EXPECT_EQ(f.check(kU32Max), Reject::kDuplicate);
}

TEST(SitlSequenceFilter, FirstAfterResetIsAcceptedWhateverItIs) {
  sitl::SequenceFilter f;
  EXPECT_EQ(f.check(0), Reject::kNone);  // zero first is not a duplicate of the initial state
  EXPECT_EQ(f.check(0), Reject::kDuplicate);
  EXPECT_EQ(f.check(1000), Reject::kNone);
  f.reset();
  EXPECT_EQ(f.check(3), Reject::kNone);
  EXPECT_EQ(f.check(4), Reject::kNone);
  f.reset();
  EXPECT_EQ(f.check(kU32Max), Reject::kNone);
  EXPECT_EQ(f.check(kU32Max - 1), Reject::kStale);
}

// ---------------------------------------------------------------- counters

TEST(SitlRejectCounts, TotalsAndPerReason) {
  sitl::RejectCounts c;
  EXPECT_EQ(c.total(), 0u);
  c.add(Reject::kNone);
  c.add(Reject::kCount);
  EXPECT_EQ(c.total(), 0u);
  std::uint64_t expected_total = 0;
  for (int r = 1; r < static_cast<int>(Reject::kCount); ++r) {
    for (int k = 0; k < r; ++k) c.add(static_cast<Reject>(r));
    expected_total += static_cast<std::uint64_t>(r);
  }
  EXPECT_EQ(c.total(), expected_total);
  EXPECT_EQ(expected_total, 36u);  // 1 + 2 + ... + 8
  for (int r = 1; r < static_cast<int>(Reject::kCount); ++r)
    EXPECT_EQ(c.by_reason[r - 1], static_cast<std::uint64_t>(r)) << sitl::to_string(static_cast<Reject>(r));
  EXPECT_EQ(c.by_reason.size(), 8u);
  EXPECT_EQ(c.by_reason[0], 1u);  // truncated
  EXPECT_EQ(c.by_reason[7], 8u);  // stale
}

TEST(SitlRejectCounts, CountsWhatTheDecoderSays) {
  sitl::RejectCounts c;
  const auto valid = valid_datagrams();
  sitl::Header h;
  sitl::MeasurementMsg m;
  Bytes bad_crc = valid[0];
  bad_crc[50] ^= 4;
  Bytes bad_magic = valid[0];
  bad_magic[0] = 0;
  c.add(decode_exact(valid[0], h, m));                          // accepted: not counted
  c.add(decode_exact(Bytes(valid[0].begin(), valid[0].begin() + 3), h, m));  // truncated
  c.add(decode_exact(bad_crc, h, m));
  c.add(decode_exact(bad_magic, h, m));
  c.add(decode_exact(valid[1], h, m));                          // bad type
  sitl::SequenceFilter f;
  c.add(f.check(2));
  c.add(f.check(2));                                            // duplicate
  EXPECT_EQ(c.total(), 5u);
  EXPECT_EQ(c.by_reason[static_cast<int>(Reject::kTruncated) - 1], 1u);
  EXPECT_EQ(c.by_reason[static_cast<int>(Reject::kBadMagic) - 1], 1u);
  EXPECT_EQ(c.by_reason[static_cast<int>(Reject::kBadType) - 1], 1u);
  EXPECT_EQ(c.by_reason[static_cast<int>(Reject::kBadCrc) - 1], 1u);
  EXPECT_EQ(c.by_reason[static_cast<int>(Reject::kDuplicate) - 1], 1u);
  EXPECT_EQ(c.by_reason[static_cast<int>(Reject::kBadLength) - 1], 0u);
}
