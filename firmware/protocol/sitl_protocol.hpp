// The software-in-the-loop protocol between the host simulator (tricopter-sim
// --sitl) and the flight computer (tricopter-fc --sitl): fixed-size, versioned,
// little-endian datagrams over UDP on 127.0.0.1. Field-by-field reference:
// firmware/README.md ("SITL protocol").
//
//   offset size  field
//        0    4  magic "TRIC" (0x54 0x52 0x49 0x43)
//        4    1  version (kVersion)
//        5    1  message type (MessageType)
//        6    2  payload length [bytes] (must equal the type's fixed size)
//        8    4  sequence number (per sender, +1 per message of that type)
//       12    8  timestamp [ns] (measurement: simulated time of the sample;
//                 command/report: the firmware's CLOCK_MONOTONIC when sent)
//       20    n  payload (all numbers little-endian; doubles IEEE 754 binary64)
//     20+n    4  CRC-32 (IEEE 802.3, reflected 0xEDB88320) of bytes [0, 20+n)
//
// Encoding writes bytes one by one (no struct punning), so the layout does not
// depend on the compiler's padding or the host's byte order. decode_*() never
// read past `size`, never allocate, never throw: a datagram is either accepted
// into the caller's struct or rejected with a reason, and nothing of a
// rejected datagram reaches the caller. Duplicate and stale sequence numbers
// are the receiver's SequenceFilter's business (they need state).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "nmpc/sample_stats.hpp"

namespace tricopter::sitl {

inline constexpr std::uint8_t kVersion = 2;
inline constexpr std::size_t kHeaderBytes = 20;
inline constexpr std::size_t kCrcBytes = 4;
// Nodes of the position set-point preview (the H-NMPC's N + 1; the firmware
// static_asserts that they agree).
inline constexpr int kPreviewNodes = 31;

enum class MessageType : std::uint8_t {
  kMeasurement = 1,  // simulator -> firmware: one sample's measurement
  kCommand = 2,      // firmware -> simulator: the answer to one measurement
  kEnd = 3,          // simulator -> firmware: the run is over, report please
  kReport = 4,       // firmware -> simulator: the firmware's figures of the run
};

// Why a datagram was refused (counted per reason on both sides).
enum class Reject : std::uint8_t {
  kNone = 0,
  kTruncated,      // shorter than header + CRC, or than the header's payload length says
  kBadMagic,
  kBadVersion,
  kBadType,        // unknown type, or a type this receiver does not take
  kBadLength,      // payload length is not the type's fixed size, or trailing bytes
  kBadCrc,
  kDuplicate,      // sequence number equal to the last accepted one (SequenceFilter)
  kStale,          // sequence number older than the last accepted one (SequenceFilter)
  kCount
};
const char* to_string(Reject r);

struct Header {
  MessageType type = MessageType::kMeasurement;
  std::uint32_t sequence = 0;
  std::uint64_t timestamp_ns = 0;
};

// kMeasurement payload: 872 bytes.
struct MeasurementMsg {
  std::array<double, 12> state{};         // x y z [m], u v w [m/s], phi theta psi [rad], p q r [rad/s]
  std::array<double, 4> applied_input{};  // Omega1..3 [rad/s], mu [rad] applied over the last sample
  std::array<std::array<double, 3>, kPreviewNodes> preview_m{};  // set-point due k intervals ahead
};

// Firmware mode at the hardware boundary (firmware/app/boundary.hpp).
enum class Mode : std::uint8_t {
  kNormal = 0,          // measurements arriving, cascade flying the mission
  kPredicting = 1,      // measurement(s) missing, fewer than the limit: estimate predicted
  kFailsafeDescent = 2, // too many missing: level attitude, slow descent from the last estimate
  kIdle = 3,            // on the ground with no measurements: motors idle
};

// kCommand payload: 296 bytes. Everything the simulator logs of one step.
struct CommandMsg {
  std::uint32_t measurement_sequence = 0;  // the measurement this answers
  Mode mode = Mode::kNormal;
  std::uint8_t estimator_running = 0;
  std::uint8_t measurement_missing = 0;    // this sample's measurement was refused or late
  std::uint8_t nmhe_status = 0, h_nmpc_status = 0, l_nmpc_status = 0;  // nmpc::SolverStatus
  std::uint16_t nmhe_qp_iterations = 0, h_nmpc_qp_iterations = 0, l_nmpc_qp_iterations = 0;
  std::array<double, 4> command{};         // Omega1..3 [rad/s], mu [rad] to the actuators
  std::array<double, 4> high_command{};    // phi*, theta*, psi* [rad], Fz* [N]
  std::array<double, 3> high_share{};      // Omega* [rad/s]
  std::array<double, 3> low_share{};       // Omega+ [rad/s]
  double low_tilt_rad = 0.0;
  std::array<double, 12> state_estimate{};
  double KF_estimate = 0.0, Ktau_estimate = 0.0;
  // Times of this step on the firmware [us]: solvers, allocation, whole step,
  // and the latency of the previous sample (measurement received -> command sent).
  double nmhe_us = 0.0, h_nmpc_us = 0.0, allocation_us = 0.0, l_nmpc_us = 0.0, loop_us = 0.0;
  double previous_latency_us = 0.0;
  // The supervisor's word on this sample (tricopter/health.hpp).
  std::uint32_t health = 0;               // HealthBit flags
  std::uint8_t flight_mode = 0;           // tricopter::FlightMode
  std::array<double, 3> setpoint_m{};     // the supervised set-point tracked [m]
  double innovation = 0.0;                // averaged normalised innovation
};

// kEnd payload: 0 bytes.
struct EndMsg {};

using Stats = nmpc::SampleStats;  // median, p99, max

// kReport payload: 8 * 8 + 8 * (kCount - 1) + 6 * 8 + 8 = 184 bytes.
struct ReportMsg {
  std::uint64_t samples = 0;               // measurements answered
  std::uint64_t deadline_misses = 0;
  std::uint64_t missing_measurements = 0;  // samples without a usable measurement
  std::uint64_t failsafe_entries = 0;
  std::uint64_t solver_failures = 0;       // solver statuses after which nothing could be applied
  std::uint64_t fallbacks = 0;             // samples flown on a fallback (prediction, failsafe, held command)
  std::uint64_t packets_received = 0;
  std::uint64_t packets_rejected = 0;
  std::array<std::uint64_t, static_cast<int>(Reject::kCount) - 1> rejected_by_reason{};  // index = Reject - 1
  Stats latency_us;                        // measurement received -> command sent
  Stats step_us;                           // FlightLoop work per sample
  std::uint64_t rti_scheme = 0;            // the firmware's tricopter::RtiScheme (0 prepare then feedback, 1 feedback first)
};

inline constexpr std::size_t kMeasurementPayload = 8 * (12 + 4 + 3 * kPreviewNodes);
inline constexpr std::size_t kCommandPayload = 4 + 6 + 3 * 2 + 8 * (4 + 4 + 3 + 3 + 1 + 12 + 2 + 6) + 4 + 1 + 8 * (3 + 1);
inline constexpr std::size_t kEndPayload = 0;
inline constexpr std::size_t kReportPayload = 8 * 8 + 8 * (static_cast<int>(Reject::kCount) - 1) + 6 * 8 + 8;
inline constexpr std::size_t kMaxDatagram = kHeaderBytes + kMeasurementPayload + kCrcBytes;

// CRC-32 (IEEE 802.3): crc32("123456789") == 0xCBF43926.
std::uint32_t crc32(const std::uint8_t* data, std::size_t size);

// Each encode_*() writes one complete datagram into buf and returns its size,
// or 0 (writing nothing) if capacity is too small. The type byte is that of the
// message overload; h.type is not consulted. No allocation.
std::size_t encode(const Header& h, const MeasurementMsg& m, std::uint8_t* buf, std::size_t capacity);
std::size_t encode(const Header& h, const CommandMsg& m, std::uint8_t* buf, std::size_t capacity);
std::size_t encode(const Header& h, const EndMsg& m, std::uint8_t* buf, std::size_t capacity);
std::size_t encode(const Header& h, const ReportMsg& m, std::uint8_t* buf, std::size_t capacity);

// Checks, in this order, size (header + CRC), magic, version, type, payload
// length, exact size, CRC, and reads the header. kNone on success; the payload
// is then decoded by the decode_*() of h.type.
Reject decode_header(const std::uint8_t* buf, std::size_t size, Header& h);
// Each decode_*() checks everything decode_header() does and the type, and
// fills `h` and `out` only on success.
Reject decode(const std::uint8_t* buf, std::size_t size, Header& h, MeasurementMsg& out);
Reject decode(const std::uint8_t* buf, std::size_t size, Header& h, CommandMsg& out);
Reject decode(const std::uint8_t* buf, std::size_t size, Header& h, EndMsg& out);
Reject decode(const std::uint8_t* buf, std::size_t size, Header& h, ReportMsg& out);

// Receiver-side ordering: accepts strictly increasing sequence numbers (the
// first one after reset() whatever it is); equal is kDuplicate, lower kStale.
// Wrap-around is not handled: at 100 Hz 2^32 samples are 497 days.
class SequenceFilter {
 public:
  Reject check(std::uint32_t sequence);  // kNone: accepted and remembered
  void reset() { has_last_ = false; }

 private:
  bool has_last_ = false;
  std::uint32_t last_ = 0;
};

// Rejection counts by reason.
struct RejectCounts {
  std::array<std::uint64_t, static_cast<int>(Reject::kCount) - 1> by_reason{};
  void add(Reject r) {
    if (r != Reject::kNone && r != Reject::kCount) ++by_reason[static_cast<int>(r) - 1];
  }
  std::uint64_t total() const {
    std::uint64_t n = 0;
    for (auto c : by_reason) n += c;
    return n;
  }
};

}  // namespace tricopter::sitl
