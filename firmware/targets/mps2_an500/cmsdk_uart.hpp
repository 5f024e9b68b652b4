// A polled driver for the ARM CMSDK APB UART (Cortex-M System Design Kit TRM,
// ARM DDI0479C), UART0 of the MPS2 boards at 0x40004000, as QEMU's mps2-an500
// models it (its first -serial). No interrupts, no heap, no FIFO: the UART
// holds one byte each way.
//
// Registers (32-bit, offsets): DATA 0x00, STATE 0x04 (bit 0 TX buffer full,
// bit 1 RX buffer full), CTRL 0x08 (bit 0 TX enable, bit 1 RX enable),
// INTSTATUS/INTCLEAR 0x0C, BAUDDIV 0x10 (>= 16; baud = clock / BAUDDIV).
#pragma once

#include <cstddef>
#include <cstdint>

namespace mcu {

class CmsdkUart {
 public:
  static constexpr std::uintptr_t kUart0 = 0x40004000u;
  explicit CmsdkUart(std::uintptr_t base = kUart0) : base_(base) {}

  // TX and RX on; baud = clock / bauddiv (bauddiv >= 16).
  void enable(std::uint32_t bauddiv = 16);
  // One received byte, if one is waiting (false: none).
  bool read(std::uint8_t& byte);
  // Writes size bytes, waiting for the transmitter before each.
  void write(const std::uint8_t* data, std::size_t size);

 private:
  volatile std::uint32_t& reg(std::uintptr_t offset) const {
    return *reinterpret_cast<volatile std::uint32_t*>(base_ + offset);
  }
  std::uintptr_t base_;
};

}  // namespace mcu
