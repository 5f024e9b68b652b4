// The split cascade's serial link (firmware/protocol/serial_frame.hpp,
// low_level_messages.hpp): the byte layout against hand-built bytes, round
// trips of both messages, every single-bit flip of a frame refused, a
// truncated frame, garbage before a frame, resynchronisation after a lost byte
// and after a corrupted frame, a false sync inside the payload, sequence gaps
// with wrap-around, and no allocation on the receive path.
#include "protocol/low_level_messages.hpp"
#include "protocol/serial_frame.hpp"
#include "protocol/sitl_protocol.hpp"
#include "tricopter/health.hpp"

#include "allocation_counter.hpp"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstring>
#include <random>
#include <vector>

namespace serial = tricopter::serial;
using Bytes = std::vector<std::uint8_t>;

namespace {

tricopter::LowLevelInput sample_input() {
  tricopter::LowLevelInput in;
  in.attitude_rad = {0.1, -0.2, 0.3};
  in.high_share_rad_s = {601.5, 602.25, 640.125};
  in.KF = 1.53e-5;
  in.Ktau = 2.1e-7;
  in.moment_disturbance_Nm = {-0.01, 0.02};
  in.attitude_state = {0.01, 0.02, -0.03, 0.4, -0.5, 0.6};
  in.flags = tricopter::kLowRun | tricopter::kLowFeedbackFirst | tricopter::kLowPrepareNext;
  return in;
}

serial::McuReply sample_reply() {
  serial::McuReply r;
  r.low.low_share_rad_s = {12.5, -3.25, 7.0};
  r.low.tilt_rad = -0.0123;
  r.low.status = nmpc::SolverStatus::kQpMaxIterations;
  r.low.qp_iterations = 17;
  r.low.health = tricopter::kHealthLowFallback;
  r.command = {605.0, 602.0, 641.0, -0.0123};
  r.mcu_flags = serial::kMcuLinkWasLost;
  r.frames_received = 1234567;
  r.crc_rejects = 3;
  r.header_rejects = 4;
  r.timeouts = 5;
  r.sequence_missed = 6;
  r.feedback_ticks = 250000;
  return r;
}

Bytes input_frame(std::uint16_t seq, const tricopter::LowLevelInput& in = sample_input()) {
  Bytes b(serial::kMaxFrame);
  b.resize(serial::encode(seq, in, b.data(), b.size()));
  return b;
}

// Every frame the deframer gives for the bytes, pushed one by one.
std::vector<serial::Frame> feed(serial::Deframer& d, const Bytes& bytes) {
  std::vector<serial::Frame> frames;
  serial::Frame f;
  for (std::uint8_t b : bytes) {
    d.push(b);
    while (d.pop(f)) frames.push_back(f);
  }
  return frames;
}

void expect_equal(const tricopter::LowLevelInput& a, const tricopter::LowLevelInput& b) {
  EXPECT_EQ(a.attitude_rad, b.attitude_rad);
  EXPECT_EQ(a.high_share_rad_s, b.high_share_rad_s);
  EXPECT_EQ(a.KF, b.KF);
  EXPECT_EQ(a.Ktau, b.Ktau);
  EXPECT_EQ(a.moment_disturbance_Nm, b.moment_disturbance_Nm);
  EXPECT_EQ(a.attitude_state, b.attitude_state);
  EXPECT_EQ(a.flags, b.flags);
}

TEST(SerialFrame, LayoutOfAnEmptyAndAOneBytePayload) {
  // Hand-built: sync, type, sequence LE, length, payload, CRC-32 LE of [type .. payload].
  Bytes b(serial::kMaxFrame);
  const std::uint8_t payload[1] = {0x42};
  ASSERT_EQ(serial::encode_frame(7, 0x1234, payload, 1, b.data(), b.size()), 11u);
  const std::uint8_t covered[5] = {7, 0x34, 0x12, 1, 0x42};
  const std::uint32_t crc = tricopter::sitl::crc32(covered, 5);
  const Bytes expected = {0xA5, 0x5A, 7, 0x34, 0x12, 1, 0x42, static_cast<std::uint8_t>(crc),
                          static_cast<std::uint8_t>(crc >> 8), static_cast<std::uint8_t>(crc >> 16),
                          static_cast<std::uint8_t>(crc >> 24)};
  EXPECT_EQ(Bytes(b.begin(), b.begin() + 11), expected);
  EXPECT_EQ(serial::encode_frame(7, 0, payload, 1, b.data(), 10), 0u) << "capacity too small";
  EXPECT_EQ(serial::encode_frame(7, 0, b.data(), serial::kMaxPayload + 1, b.data(), b.size()), 0u);
}

TEST(SerialFrame, RoundTripOfBothMessages) {
  serial::Deframer d(serial::low_level_frame_spec);
  const auto frames = feed(d, input_frame(41));
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].sequence, 41);
  tricopter::LowLevelInput in;
  ASSERT_TRUE(serial::decode(frames[0], in));
  expect_equal(in, sample_input());
  serial::McuReply r;
  EXPECT_FALSE(serial::decode(frames[0], r)) << "an input is not a reply";

  Bytes b(serial::kMaxFrame);
  b.resize(serial::encode(65535, sample_reply(), b.data(), b.size()));
  EXPECT_EQ(b.size(), serial::kHeaderBytes + serial::kMcuReplyPayload + serial::kCrcBytes);
  const auto replies = feed(d, b);
  ASSERT_EQ(replies.size(), 1u);
  EXPECT_EQ(replies[0].sequence, 65535);
  ASSERT_TRUE(serial::decode(replies[0], r));
  const serial::McuReply e = sample_reply();
  EXPECT_EQ(r.low.low_share_rad_s, e.low.low_share_rad_s);
  EXPECT_EQ(r.low.tilt_rad, e.low.tilt_rad);
  EXPECT_EQ(r.low.status, e.low.status);
  EXPECT_EQ(r.low.qp_iterations, e.low.qp_iterations);
  EXPECT_EQ(r.low.health, e.low.health);
  EXPECT_EQ(r.command, e.command);
  EXPECT_EQ(r.mcu_flags, e.mcu_flags);
  EXPECT_EQ(r.frames_received, e.frames_received);
  EXPECT_EQ(r.crc_rejects, e.crc_rejects);
  EXPECT_EQ(r.header_rejects, e.header_rejects);
  EXPECT_EQ(r.timeouts, e.timeouts);
  EXPECT_EQ(r.sequence_missed, e.sequence_missed);
  EXPECT_EQ(r.feedback_ticks, e.feedback_ticks);
  EXPECT_EQ(d.counts().frames, 2u);
  EXPECT_EQ(d.counts().crc_rejects + d.counts().header_rejects + d.counts().skipped_bytes, 0u);
}

TEST(SerialFrame, NonFiniteValuesTravelBitExact) {
  tricopter::LowLevelInput in = sample_input();
  in.attitude_state[2] = std::nan("");
  in.KF = -INFINITY;
  serial::Deframer d(serial::low_level_frame_spec);
  const auto frames = feed(d, input_frame(1, in));
  ASSERT_EQ(frames.size(), 1u);
  tricopter::LowLevelInput out;
  ASSERT_TRUE(serial::decode(frames[0], out));
  EXPECT_TRUE(std::isnan(out.attitude_state[2]));
  EXPECT_EQ(out.KF, -INFINITY);
}

TEST(SerialFrame, EveryFlippedBitIsRefusedAndTheNextFrameStillArrives) {
  const Bytes good = input_frame(9), next = input_frame(10);
  for (std::size_t bit = 0; bit < 8 * good.size(); ++bit) {
    serial::Deframer d(serial::low_level_frame_spec);
    Bytes bad = good;
    bad[bit / 8] ^= static_cast<std::uint8_t>(1u << (bit % 8));
    Bytes stream = bad;
    stream.insert(stream.end(), next.begin(), next.end());
    const auto frames = feed(d, stream);
    ASSERT_EQ(frames.size(), 1u) << "bit " << bit;
    EXPECT_EQ(frames[0].sequence, 10) << "bit " << bit << ": only the intact frame";
    // In the covered bytes and the CRC: a CRC reject; in the sync: skipped
    // bytes; in type or length: a header reject.
    const std::size_t byte = bit / 8;
    if (byte >= serial::kHeaderBytes) {
      EXPECT_EQ(d.counts().crc_rejects, 1u) << "bit " << bit;
    } else if (byte == 2 || byte == 5) {
      EXPECT_GE(d.counts().header_rejects + d.counts().skipped_bytes, 1u) << "bit " << bit;
    }
  }
}

TEST(SerialFrame, TruncatedFrameGivesNothingThenResyncs) {
  serial::Deframer d(serial::low_level_frame_spec);
  const Bytes good = input_frame(3);
  const Bytes half(good.begin(), good.begin() + static_cast<long>(good.size() / 2));
  EXPECT_TRUE(feed(d, half).empty()) << "half a frame is no frame";
  // The rest never comes; the next frame does. Its bytes complete the
  // truncated one's length: that CRC fails and the scan finds the real frame.
  const auto frames = feed(d, input_frame(4));
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].sequence, 4);
  EXPECT_GE(d.counts().crc_rejects, 1u);
}

TEST(SerialFrame, GarbageBeforeAFrame) {
  std::mt19937 rng(12);
  Bytes stream(500);
  for (auto& b : stream) b = static_cast<std::uint8_t>(rng());
  stream.push_back(serial::kSync0);  // a sync start that leads nowhere
  const Bytes good = input_frame(77);
  stream.insert(stream.end(), good.begin(), good.end());
  serial::Deframer d(serial::low_level_frame_spec);
  const auto frames = feed(d, stream);
  ASSERT_EQ(frames.size(), 1u);
  EXPECT_EQ(frames[0].sequence, 77);
  EXPECT_GT(d.counts().skipped_bytes, 400u);
}

TEST(SerialFrame, ResyncAfterALostByteMidFrame) {
  const Bytes a = input_frame(1), b = input_frame(2), c = input_frame(3);
  for (std::size_t lost = 0; lost < a.size(); ++lost) {
    Bytes stream = a;
    stream.erase(stream.begin() + static_cast<long>(lost));
    stream.insert(stream.end(), b.begin(), b.end());
    stream.insert(stream.end(), c.begin(), c.end());
    serial::Deframer d(serial::low_level_frame_spec);
    const auto frames = feed(d, stream);
    ASSERT_EQ(frames.size(), 2u) << "byte " << lost << " lost";
    EXPECT_EQ(frames[0].sequence, 2);
    EXPECT_EQ(frames[1].sequence, 3);
  }
}

TEST(SerialFrame, FalseSyncInsideAPayloadDoesNotHideTheFrame) {
  // A payload holding sync bytes followed by a valid-looking header.
  tricopter::LowLevelInput in = sample_input();
  const std::uint8_t fake[8] = {0xA5, 0x5A, 1, 0, 0, 129, 0, 0};
  std::memcpy(&in.KF, fake, 8);
  const Bytes good = input_frame(5, in);
  Bytes stream = {0xA5, 0x5A, 2};  // a broken start just before it
  stream.insert(stream.end(), good.begin(), good.end());
  serial::Deframer d(serial::low_level_frame_spec);
  const auto frames = feed(d, stream);
  ASSERT_EQ(frames.size(), 1u);
  tricopter::LowLevelInput out;
  ASSERT_TRUE(serial::decode(frames[0], out));
  EXPECT_EQ(std::memcmp(&out.KF, fake, 8), 0);
}

TEST(SerialFrame, CrcRejectsInARowAreCountedUntilAGoodFrame) {
  serial::Deframer d(serial::low_level_frame_spec);
  for (int i = 0; i < 3; ++i) {
    Bytes bad = input_frame(static_cast<std::uint16_t>(i));
    bad[20] ^= 0x10;
    EXPECT_TRUE(feed(d, bad).empty());
  }
  EXPECT_EQ(d.crc_rejects_in_row(), 3u);
  EXPECT_EQ(feed(d, input_frame(3)).size(), 1u);
  EXPECT_EQ(d.crc_rejects_in_row(), 0u);
  EXPECT_EQ(d.counts().crc_rejects, 3u);
}

TEST(SerialFrame, UnknownTypeAndWrongLengthAreRefused) {
  Bytes b(serial::kMaxFrame);
  const std::uint8_t payload[129] = {};
  b.resize(serial::encode_frame(9, 1, payload, 129, b.data(), b.size()));  // unknown type
  serial::Deframer d(serial::low_level_frame_spec);
  EXPECT_TRUE(feed(d, b).empty());
  Bytes w(serial::kMaxFrame);
  w.resize(serial::encode_frame(1, 2, payload, 128, w.data(), w.size()));  // kLowInput, one byte short
  EXPECT_TRUE(feed(d, w).empty());
  EXPECT_GE(d.counts().header_rejects, 2u);
  EXPECT_EQ(d.counts().frames, 0u);
}

TEST(SerialFrame, SequenceGaps) {
  serial::SequenceGaps g;
  EXPECT_EQ(g.accept(65530), 0);  // the first: whatever it is
  EXPECT_EQ(g.accept(65531), 0);
  EXPECT_EQ(g.accept(65534), 2);  // 65532, 65533 lost
  EXPECT_EQ(g.accept(1), 2);      // across the wrap: 65535, 0 lost
  EXPECT_EQ(g.accept(1), -1);     // a repeat
  EXPECT_EQ(g.accept(65000), -1); // older
  EXPECT_EQ(g.accept(2), 0);
  EXPECT_EQ(g.missed(), 4u);
  EXPECT_EQ(g.repeats(), 2u);
}

TEST(SerialFrame, ReceivePathDoesNotAllocate) {
  const Bytes stream = input_frame(1);
  serial::Deframer d(serial::low_level_frame_spec);
  serial::Frame f;
  tricopter::LowLevelInput in;
  nmpc::test::AllocationScope scope;
  int got = 0;
  for (std::uint8_t b : stream) {
    d.push(b);
    while (d.pop(f)) got += serial::decode(f, in) ? 1 : 0;
  }
  EXPECT_EQ(scope.count(), 0u);
  EXPECT_EQ(got, 1);
}

}  // namespace
