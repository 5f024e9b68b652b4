// A framed, CRC-checked protocol for a byte stream (a UART, or the TCP socket
// that stands for one in SITL): the split cascade's link between the flight
// computer and the microcontroller (firmware/README.md, "Split cascade").
// Shared by both sides: C++17, no heap, no exceptions, builds for
// arm-none-eabi.
//
//   offset size  field
//        0    2  sync 0xA5 0x5A
//        2    1  type (the user's; FrameSpec says which are known and how long)
//        3    2  sequence number, little-endian (per sender, +1 per frame)
//        5    1  payload length n [bytes] (<= kMaxPayload)
//        6    n  payload
//      6+n    4  CRC-32 (IEEE 802.3, sitl::crc32) of bytes [2, 6+n), little-endian
//
// The receiver (Deframer) takes the stream a byte at a time and resynchronises
// by itself: bytes before a sync are dropped; a header of an unknown type or a
// wrong length, or a frame whose CRC does not match, gives up that sync and
// scans on from the byte after it, so a frame that follows garbage, a lost
// byte or a corrupted frame is still found. Sequence gaps are counted by the
// receiver's SequenceGaps.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace tricopter::serial {

inline constexpr std::uint8_t kSync0 = 0xA5, kSync1 = 0x5A;
inline constexpr std::size_t kHeaderBytes = 6;
inline constexpr std::size_t kCrcBytes = 4;
inline constexpr std::size_t kMaxPayload = 255;
inline constexpr std::size_t kMaxFrame = kHeaderBytes + kMaxPayload + kCrcBytes;

struct Frame {
  std::uint8_t type = 0;
  std::uint16_t sequence = 0;
  std::uint8_t size = 0;  // payload bytes
  std::array<std::uint8_t, kMaxPayload> payload{};
};

// Which types a receiver knows and their payload length: the payload length
// of `type`, or -1 for a type it does not take.
using FrameSpec = int (*)(std::uint8_t type);

// Writes one frame into buf; returns its size, or 0 (nothing written) if
// size > kMaxPayload or capacity is too small.
std::size_t encode_frame(std::uint8_t type, std::uint16_t sequence, const std::uint8_t* payload, std::size_t size,
                         std::uint8_t* buf, std::size_t capacity);

// Receive-side counts since construction.
struct DeframerCounts {
  std::uint64_t frames = 0;          // accepted
  std::uint64_t crc_rejects = 0;     // a complete frame whose CRC did not match
  std::uint64_t header_rejects = 0;  // a sync followed by an unknown type or a wrong length
  std::uint64_t skipped_bytes = 0;   // bytes dropped while looking for a sync
};

class Deframer {
 public:
  explicit Deframer(FrameSpec spec) : spec_(spec) {}

  // Appends one received byte. Call pop() after each push() until it says no.
  void push(std::uint8_t byte);
  // The next complete, valid frame in the bytes pushed so far (true), or
  // false when more bytes are needed.
  bool pop(Frame& out);
  // Forgets a partial frame (the counts stay).
  void clear() { n_ = 0; }
  // CRC rejects since the last accepted frame (a run of them: the link is bad).
  std::uint32_t crc_rejects_in_row() const { return crc_in_row_; }
  const DeframerCounts& counts() const { return counts_; }

 private:
  void drop(std::size_t bytes);

  FrameSpec spec_;
  std::array<std::uint8_t, kMaxFrame> buf_{};
  std::size_t n_ = 0;
  std::uint32_t crc_in_row_ = 0;
  DeframerCounts counts_;
};

// Sequence numbers as they arrive: the frames that went missing between two
// received ones (16-bit wrap-around handled: a step of 1..32767 forward is
// new, anything else a repeat or a reordering).
class SequenceGaps {
 public:
  // Returns the frames missed before this one (0: in order); -1: a repeat or
  // older than the last one (ignore it).
  int accept(std::uint16_t sequence);
  std::uint64_t missed() const { return missed_; }
  std::uint64_t repeats() const { return repeats_; }

 private:
  bool has_last_ = false;
  std::uint16_t last_ = 0;
  std::uint64_t missed_ = 0, repeats_ = 0;
};

}  // namespace tricopter::serial
