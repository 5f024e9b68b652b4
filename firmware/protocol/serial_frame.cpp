// The serial framing (serial_frame.hpp). No heap, no exceptions.
#include "protocol/serial_frame.hpp"

#include <cstring>

#include "protocol/sitl_protocol.hpp"  // sitl::crc32: one CRC-32 for both links

namespace tricopter::serial {
namespace {

std::uint32_t read_u32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
         static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24;
}

}  // namespace

std::size_t encode_frame(std::uint8_t type, std::uint16_t sequence, const std::uint8_t* payload, std::size_t size,
                         std::uint8_t* buf, std::size_t capacity) {
  if (size > kMaxPayload || capacity < kHeaderBytes + size + kCrcBytes) return 0;
  buf[0] = kSync0;
  buf[1] = kSync1;
  buf[2] = type;
  buf[3] = static_cast<std::uint8_t>(sequence & 0xFF);
  buf[4] = static_cast<std::uint8_t>(sequence >> 8);
  buf[5] = static_cast<std::uint8_t>(size);
  if (size > 0) std::memcpy(buf + kHeaderBytes, payload, size);
  const std::uint32_t crc = sitl::crc32(buf + 2, kHeaderBytes - 2 + size);
  for (int i = 0; i < 4; ++i) buf[kHeaderBytes + size + i] = static_cast<std::uint8_t>(crc >> (8 * i));
  return kHeaderBytes + size + kCrcBytes;
}

void Deframer::push(std::uint8_t byte) {
  // The buffer never holds a complete frame's worth without pop() deciding on
  // it, so it cannot overflow when pop() is called after each push().
  if (n_ == buf_.size()) drop(1);
  buf_[n_++] = byte;
}

void Deframer::drop(std::size_t bytes) {
  std::memmove(buf_.data(), buf_.data() + bytes, n_ - bytes);
  n_ -= bytes;
}

bool Deframer::pop(Frame& out) {
  while (n_ > 0) {
    if (buf_[0] != kSync0 || (n_ >= 2 && buf_[1] != kSync1)) {
      ++counts_.skipped_bytes;
      drop(1);
      continue;
    }
    if (n_ < kHeaderBytes) return false;
    const int expected = spec_(buf_[2]);
    if (expected < 0 || expected != buf_[5]) {
      ++counts_.header_rejects;
      drop(1);  // not a frame start after all: scan on from the next byte
      continue;
    }
    const std::size_t size = buf_[5], total = kHeaderBytes + size + kCrcBytes;
    if (n_ < total) return false;
    if (read_u32(buf_.data() + kHeaderBytes + size) != sitl::crc32(buf_.data() + 2, kHeaderBytes - 2 + size)) {
      ++counts_.crc_rejects;
      ++crc_in_row_;
      drop(1);
      continue;
    }
    out.type = buf_[2];
    out.sequence = static_cast<std::uint16_t>(buf_[3] | buf_[4] << 8);
    out.size = static_cast<std::uint8_t>(size);
    std::memcpy(out.payload.data(), buf_.data() + kHeaderBytes, size);
    drop(total);
    ++counts_.frames;
    crc_in_row_ = 0;
    return true;
  }
  return false;
}

int SequenceGaps::accept(std::uint16_t sequence) {
  if (!has_last_) {
    has_last_ = true;
    last_ = sequence;
    return 0;
  }
  const std::uint16_t step = static_cast<std::uint16_t>(sequence - last_);
  if (step == 0 || step >= 0x8000) {
    ++repeats_;
    return -1;
  }
  last_ = sequence;
  missed_ += step - 1u;
  return step - 1;
}

}  // namespace tricopter::serial
