// Sequential little-endian byte writer and reader for the wire formats of
// firmware/protocol/ (the SITL datagrams, the split cascade's serial
// messages): every number byte by byte, doubles as their IEEE 754 binary64
// bits, so the layout depends on neither padding nor the host's byte order.
// The caller checks capacity and size. Header-only; no heap, no exceptions.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>

namespace tricopter::byte_io {

// Sequential little-endian writer; the caller has checked the capacity.
class Writer {
 public:
  explicit Writer(std::uint8_t* buf) : p_(buf) {}
  void u8(std::uint8_t v) { p_[n_++] = v; }
  void u16(std::uint16_t v) {
    for (int i = 0; i < 2; ++i) u8(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  void u32(std::uint32_t v) {
    for (int i = 0; i < 4; ++i) u8(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  void u64(std::uint64_t v) {
    for (int i = 0; i < 8; ++i) u8(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  void f64(double v) {
    std::uint64_t bits = 0;
    static_assert(sizeof bits == sizeof v, "IEEE 754 binary64 double");
    std::memcpy(&bits, &v, sizeof bits);
    u64(bits);
  }
  template <std::size_t N>
  void f64s(const std::array<double, N>& a) {
    for (double v : a) f64(v);
  }
  std::size_t size() const { return n_; }

 private:
  std::uint8_t* p_;
  std::size_t n_ = 0;
};

// Sequential little-endian reader; the caller has checked the size.
class Reader {
 public:
  explicit Reader(const std::uint8_t* buf) : p_(buf) {}
  std::uint8_t u8() { return p_[n_++]; }
  std::uint16_t u16() {
    std::uint16_t v = 0;
    for (int i = 0; i < 2; ++i) v = static_cast<std::uint16_t>(v | (static_cast<std::uint16_t>(u8()) << (8 * i)));
    return v;
  }
  std::uint32_t u32() {
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(u8()) << (8 * i);
    return v;
  }
  std::uint64_t u64() {
    std::uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(u8()) << (8 * i);
    return v;
  }
  double f64() {
    const std::uint64_t bits = u64();
    double v = 0.0;
    std::memcpy(&v, &bits, sizeof v);
    return v;
  }
  template <std::size_t N>
  void f64s(std::array<double, N>& a) {
    for (double& v : a) v = f64();
  }
  std::size_t size() const { return n_; }

 private:
  const std::uint8_t* p_;
  std::size_t n_ = 0;
};

}  // namespace tricopter::byte_io
