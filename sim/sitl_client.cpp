#include "sim/sitl_client.hpp"

#include "protocol/loop_telemetry.hpp"

#include "nmpc/clock.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace nmpc::sim {
namespace sitl = tricopter::sitl;

SitlClient::SitlClient(const std::string& address, double timeout_s, bool realtime)
    : address_(address), timeout_ns_(static_cast<std::uint64_t>(timeout_s * 1e9)), realtime_(realtime) {
  const auto colon = address.rfind(':');
  long port = -1;
  if (colon != std::string::npos) {
    try {
      std::size_t used = 0;
      port = std::stol(address.substr(colon + 1), &used);
      if (used != address.size() - colon - 1) port = -1;
    } catch (const std::exception&) {
      port = -1;
    }
  }
  if (port <= 0 || port > 65535 || !sitl::UdpSocket::resolve(address.substr(0, colon), static_cast<std::uint16_t>(port), &firmware_)) {
    throw std::runtime_error("--sitl: expected HOST:PORT with an IPv4 host, got '" + address + "'");
  }
  std::string error;
  if (!socket_.open("127.0.0.1", 0, &error)) throw std::runtime_error("--sitl: " + error);
}

bool SitlClient::take(const std::uint8_t* buf, long size) {
  ++figures_.packets_received;
  sitl::Header h;
  sitl::CommandMsg c;
  sitl::Reject r = sitl::decode(buf, static_cast<std::size_t>(size), h, c);
  if (r == sitl::Reject::kNone) r = command_order_.check(h.sequence);
  if (r == sitl::Reject::kNone && c.measurement_sequence >= sequence_) r = sitl::Reject::kStale;  // answers nothing sent
  if (r != sitl::Reject::kNone) {
    ++figures_.packets_rejected;
    if (r == sitl::Reject::kDuplicate) ++figures_.duplicates;
    return false;
  }
  last_ = c;
  have_command_ = true;
  last_command_ns_ = nmpc::now_ns();
  return true;
}

const tricopter::LoopOutput& SitlClient::step(const tricopter::Measurement& z,
                                              const tricopter::FlightLoop::PositionPreview& setpoints_m, double t_s,
                                              std::uint64_t deadline_ns) {
  sitl::Header h;
  h.type = sitl::MessageType::kMeasurement;
  h.sequence = sequence_;
  h.timestamp_ns = static_cast<std::uint64_t>(std::llround(t_s * 1e9));
  sitl::MeasurementMsg m;
  m.state = z.state;
  m.applied_input = z.applied_input;
  for (int k = 0; k < sitl::kPreviewNodes; ++k) m.preview_m[k] = setpoints_m[k];
  const std::size_t n = sitl::encode(h, m, out_buf_, sizeof out_buf_);
  if (n == 0 || !socket_.send_to(firmware_, out_buf_, n)) throw std::runtime_error("--sitl: cannot send to " + address_);
  ++figures_.packets_sent;
  const std::uint32_t expected = sequence_++;
  const std::uint64_t sent_ns = nmpc::now_ns();
  if (!realtime_) {
    // Lock-step: the plant waits for this sample's command.
    const std::uint64_t give_up = sent_ns + timeout_ns_;
    const auto retransmit_ns = static_cast<std::uint64_t>(kRetransmitS * 1e9);
    std::uint64_t resend = sent_ns + retransmit_ns;
    for (;;) {
      sockaddr_in from{};
      const long got = socket_.receive_until(std::min(resend, give_up), buf_, sizeof buf_ - 1, &from);
      if (got == sitl::UdpSocket::kError) throw std::runtime_error("--sitl: receive failed");
      if (got == sitl::UdpSocket::kInterrupted) continue;
      if (got == sitl::UdpSocket::kTimeout && nmpc::now_ns() < give_up) {
        if (socket_.send_to(firmware_, out_buf_, n)) ++figures_.packets_sent;
        ++figures_.retransmissions;
        resend += retransmit_ns;
        continue;
      }
      if (got == sitl::UdpSocket::kTimeout) {
        ++figures_.command_timeouts;
        char msg[200];
        std::snprintf(msg, sizeof msg, "no command from the firmware at %s for the sample at t = %.2f s within %.1f s "
                      "(is tricopter-fc --sitl running?)", address_.c_str(), t_s, 1e-9 * static_cast<double>(timeout_ns_));
        throw std::runtime_error(msg);
      }
      if (take(buf_, got) && last_.measurement_sequence == expected) break;
    }
  } else {
    // Real time: whatever arrives until the end of this sample; the newest counts.
    bool answered = false;
    for (;;) {
      sockaddr_in from{};
      const long got = socket_.receive_until(deadline_ns, buf_, sizeof buf_ - 1, &from);
      if (got == sitl::UdpSocket::kError) throw std::runtime_error("--sitl: receive failed");
      if (got == sitl::UdpSocket::kInterrupted) continue;
      if (got == sitl::UdpSocket::kTimeout) break;
      if (take(buf_, got) && last_.measurement_sequence == expected) answered = true;
    }
    if (!answered) ++figures_.command_timeouts;
    const std::uint64_t now = nmpc::now_ns();
    const std::uint64_t since = have_command_ ? last_command_ns_ : sent_ns - static_cast<std::uint64_t>(t_s * 1e9);
    if (now > since + timeout_ns_) {
      char msg[200];
      std::snprintf(msg, sizeof msg, "no command from the firmware at %s for %.1f s (at t = %.2f s)", address_.c_str(),
                    1e-9 * static_cast<double>(timeout_ns_), t_s);
      throw std::runtime_error(msg);
    }
    if (!have_command_) {
      out_ = tricopter::LoopOutput{};  // nothing yet: motors stay off
      return out_;
    }
  }
  out_ = sitl::unpack(last_);
  return out_;
}

void SitlClient::finish() {
  sitl::Header h;
  h.type = sitl::MessageType::kEnd;
  h.sequence = 0;
  h.timestamp_ns = nmpc::now_ns();
  const std::size_t n = sitl::encode(h, sitl::EndMsg{}, out_buf_, sizeof out_buf_);
  const std::uint64_t give_up = nmpc::now_ns() + std::min<std::uint64_t>(timeout_ns_, 5000000000ull);
  std::uint64_t resend = 0;
  while (!figures_.have_report) {
    const std::uint64_t now = nmpc::now_ns();
    if (now >= give_up) return;
    if (now >= resend) {  // UDP: say it again until answered
      if (n > 0 && socket_.send_to(firmware_, out_buf_, n)) ++figures_.packets_sent;
      resend = now + 200000000ull;
    }
    sockaddr_in from{};
    const long got = socket_.receive_until(std::min(resend, give_up), buf_, sizeof buf_ - 1, &from);
    if (got < 0) continue;
    ++figures_.packets_received;
    sitl::Header rh;
    sitl::Header ch;
    sitl::CommandMsg late;
    if (sitl::decode(buf_, static_cast<std::size_t>(got), rh, figures_.firmware) == sitl::Reject::kNone) {
      figures_.have_report = true;
    } else if (sitl::decode(buf_, static_cast<std::size_t>(got), ch, late) != sitl::Reject::kNone) {
      ++figures_.packets_rejected;  // a late command is no error; anything else is
    }
  }
}

}  // namespace nmpc::sim
