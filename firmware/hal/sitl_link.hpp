// `sitl` backend: measurements from and commands to tricopter-sim over UDP on
// 127.0.0.1 (protocol/sitl_protocol.hpp). The firmware listens on a port and
// answers whoever sent the last accepted measurement.
//
// Every datagram is checked (length, magic, version, type, CRC, then sequence
// order) before anything of it is used; a refused one is counted by reason and
// dropped. Several queued measurements: the newest is taken, the others are
// counted as superseded (late). A duplicate of the measurement last answered
// is refused as such, and the command that answered it is sent again.
#pragma once

#include <cstdint>
#include <string>

#include "hal/hal.hpp"
#include "protocol/udp_socket.hpp"

namespace tricopter::fc {

class SitlLink final : public MeasurementSource, public CommandSink {
 public:
  // Binds 127.0.0.1:port; false with a message if it cannot.
  bool open(std::uint16_t port, std::string* error);

  Receive receive(std::uint64_t deadline_ns, TimedMeasurement& out) override;
  bool send(const sitl::CommandMsg& command) override;
  void report(const sitl::ReportMsg& report) override;

  std::uint64_t packets_received() const { return received_; }
  const sitl::RejectCounts& rejected() const { return rejected_; }
  std::uint64_t superseded() const { return superseded_; }
  std::uint64_t commands_resent() const { return resent_; }
  std::uint16_t port() const { return socket_.local_port(); }

 private:
  // One datagram through every check; true if it was a new measurement (into
  // out) or the end message (end = true).
  bool take(const std::uint8_t* buf, long size, const sockaddr_in& from, std::uint64_t arrival_ns,
            TimedMeasurement& out, bool& end);
  static constexpr int kMaxDrain = 256;  // datagrams read per receive() once a measurement is in hand

  sitl::UdpSocket socket_;
  sitl::SequenceFilter measurement_order_;
  sockaddr_in peer_{};
  bool has_peer_ = false;
  std::uint32_t command_sequence_ = 0;
  std::uint64_t received_ = 0, superseded_ = 0;
  sitl::RejectCounts rejected_;
  sitl::MeasurementMsg msg_;
  // The last command as sent: a duplicate of the measurement it answered (the
  // simulator retransmits when a datagram was lost) gets it again, unrecomputed.
  std::uint8_t last_command_[sitl::kMaxDatagram] = {};
  std::size_t last_command_size_ = 0;
  std::uint32_t last_answered_ = 0;
  std::uint64_t resent_ = 0;
  std::uint8_t buf_[sitl::kMaxDatagram + 1] = {};
};

}  // namespace tricopter::fc
