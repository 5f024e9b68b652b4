#include "hal/sitl_link.hpp"

#include "nmpc/clock.hpp"

#include <algorithm>

namespace tricopter::fc {

bool SitlLink::open(std::uint16_t port, std::string* error) {
  measurement_order_.reset();
  has_peer_ = false;
  return socket_.open("127.0.0.1", port, error);
}

bool SitlLink::take(const std::uint8_t* buf, long size, const sockaddr_in& from, std::uint64_t arrival_ns,
                    TimedMeasurement& out, bool& end) {
  ++received_;
  const auto n = static_cast<std::size_t>(size);
  sitl::Header h;
  sitl::Reject r = sitl::decode_header(buf, n, h);
  if (r == sitl::Reject::kNone && h.type == sitl::MessageType::kEnd) {
    sitl::EndMsg e;
    r = sitl::decode(buf, n, h, e);
    // Only the simulator being answered may end the run.
    const bool from_peer = !has_peer_ || (from.sin_addr.s_addr == peer_.sin_addr.s_addr && from.sin_port == peer_.sin_port);
    if (r == sitl::Reject::kNone && !from_peer) r = sitl::Reject::kBadType;
    if (r == sitl::Reject::kNone) {
      peer_ = from;
      has_peer_ = true;
      end = true;
      return true;
    }
  } else if (r == sitl::Reject::kNone) {
    r = sitl::decode(buf, n, h, msg_);  // kBadType for anything but a measurement
    if (r == sitl::Reject::kNone) r = measurement_order_.check(h.sequence);
  }
  if (r != sitl::Reject::kNone) {
    rejected_.add(r);
    if (r == sitl::Reject::kDuplicate && last_command_size_ > 0 && h.sequence == last_answered_) {
      socket_.send_to(from, last_command_, last_command_size_);
      ++resent_;
    }
    return false;
  }
  std::copy(msg_.state.begin(), msg_.state.end(), out.z.state.begin());
  std::copy(msg_.applied_input.begin(), msg_.applied_input.end(), out.z.applied_input.begin());
  static_assert(sitl::kPreviewNodes == static_cast<int>(FlightLoop::PositionPreview().size()),
                "the protocol's preview must be the H-NMPC's N + 1 nodes");
  for (int k = 0; k < sitl::kPreviewNodes; ++k) out.setpoints_m[k] = msg_.preview_m[k];
  out.stamp_ns = h.timestamp_ns;
  out.sequence = h.sequence;
  out.received_ns = arrival_ns;
  peer_ = from;
  has_peer_ = true;
  return true;
}

Receive SitlLink::receive(std::uint64_t deadline_ns, TimedMeasurement& out) {
  bool got = false;
  for (int drained = 0;; ++drained) {
    sockaddr_in from{};
    std::uint64_t arrival = 0;
    // Once one measurement is in hand, only drain what is already queued, and
    // not for ever: a flood must not hold the loop past its deadline.
    if (got && drained >= kMaxDrain) return Receive::kMeasurement;
    if (!got && deadline_ns != 0 && drained > 0 && nmpc::now_ns() >= deadline_ns) return Receive::kTimeout;
    const long n = socket_.receive_until(got ? 0 : deadline_ns, buf_, sizeof buf_ - 1, &from, &arrival);
    if (n < 0) return got ? Receive::kMeasurement : Receive::kTimeout;
    bool end = false;
    const bool had = got;
    if (take(buf_, n, from, arrival, out, end)) {
      if (end) return Receive::kEnd;
      if (had) ++superseded_;
      got = true;
    }
  }
}

bool SitlLink::send(const sitl::CommandMsg& command) {
  if (!has_peer_) return false;
  sitl::Header h;
  h.type = sitl::MessageType::kCommand;
  h.sequence = command_sequence_++;
  h.timestamp_ns = nmpc::now_ns();
  const std::size_t n = sitl::encode(h, command, last_command_, sizeof last_command_);
  last_command_size_ = n;
  last_answered_ = command.measurement_sequence;
  return n > 0 && socket_.send_to(peer_, last_command_, n);
}

void SitlLink::report(const sitl::ReportMsg& report) {
  if (!has_peer_) return;
  sitl::Header h;
  h.type = sitl::MessageType::kReport;
  h.sequence = 0;
  h.timestamp_ns = nmpc::now_ns();
  const std::size_t n = sitl::encode(h, report, buf_, sizeof buf_);
  if (n > 0) socket_.send_to(peer_, buf_, n);
}

}  // namespace tricopter::fc
