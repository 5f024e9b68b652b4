#include "cmsdk_uart.hpp"

namespace mcu {
namespace {
constexpr std::uintptr_t kData = 0x00, kState = 0x04, kCtrl = 0x08, kBaudDiv = 0x10;
constexpr std::uint32_t kTxFull = 1u << 0, kRxFull = 1u << 1, kTxEnable = 1u << 0, kRxEnable = 1u << 1;
}  // namespace

void CmsdkUart::enable(std::uint32_t bauddiv) {
  reg(kBaudDiv) = bauddiv < 16 ? 16 : bauddiv;
  reg(kCtrl) = kTxEnable | kRxEnable;
}

bool CmsdkUart::read(std::uint8_t& byte) {
  if (!(reg(kState) & kRxFull)) return false;
  byte = static_cast<std::uint8_t>(reg(kData) & 0xFF);
  return true;
}

void CmsdkUart::write(const std::uint8_t* data, std::size_t size) {
  for (std::size_t i = 0; i < size; ++i) {
    while (reg(kState) & kTxFull) {
    }
    reg(kData) = data[i];
  }
}

}  // namespace mcu
