// The simulator's end of the SITL link: tricopter-sim --sitl HOST:PORT flies
// the scenario with the flight loop in another process (tricopter-fc --sitl,
// native or under qemu-aarch64) instead of in-process.
//
// Lock-step (default): each sample's measurement is sent and the plant waits
// for the command that answers it, sending the measurement again every
// kRetransmitS (UDP may drop a datagram; the firmware answers a duplicate with
// the same command); no answer within the timeout ends the run with an error
// naming the firmware's address. Real time: the plant is paced
// by the wall clock, the newest command that arrived by the end of a sample is
// applied over the next (the last one held if none came), and only a silence
// longer than the timeout ends the run.
//
// Every datagram from the firmware goes through the protocol's checks; refused
// ones are counted and never reach the plant.
#pragma once

#include <cstdint>
#include <string>

#include "protocol/sitl_protocol.hpp"
#include "protocol/udp_socket.hpp"
#include "tricopter/flight_loop.hpp"

namespace nmpc::sim {

struct SitlFigures {
  std::uint64_t packets_sent = 0;
  std::uint64_t packets_received = 0;
  std::uint64_t packets_rejected = 0;    // refused by the simulator's checks
  std::uint64_t command_timeouts = 0;    // samples without their command in time
  std::uint64_t retransmissions = 0;     // lock-step: measurements sent again (a datagram was lost)
  std::uint64_t duplicates = 0;          // of packets_rejected: commands received twice (after a retransmission)
  bool have_report = false;              // the firmware answered the end message
  tricopter::sitl::ReportMsg firmware;   // the firmware's own figures
};

class SitlClient {
 public:
  static constexpr double kRetransmitS = 1.0;

  // address "HOST:PORT"; throws std::runtime_error if it is malformed or the
  // socket cannot be opened.
  SitlClient(const std::string& address, double timeout_s, bool realtime);

  // Lock-step: sends z and waits for its command; throws std::runtime_error
  // after the timeout. Real time: sends z, waits until deadline_ns for commands
  // and returns the newest one received so far.
  const tricopter::LoopOutput& step(const tricopter::Measurement& z,
                                    const tricopter::FlightLoop::PositionPreview& setpoints_m, double t_s,
                                    std::uint64_t deadline_ns = 0);
  // Tells the firmware the run is over and waits (up to the timeout) for its report.
  void finish();

  const SitlFigures& figures() const { return figures_; }
  bool realtime() const { return realtime_; }

 private:
  // Takes one datagram from the firmware; true if it is a new command.
  bool take(const std::uint8_t* buf, long size);

  tricopter::sitl::UdpSocket socket_;
  sockaddr_in firmware_{};
  std::string address_;
  std::uint64_t timeout_ns_;
  bool realtime_;
  std::uint32_t sequence_ = 0;
  tricopter::sitl::SequenceFilter command_order_;
  tricopter::sitl::CommandMsg last_;
  bool have_command_ = false;
  std::uint64_t last_command_ns_ = 0;
  tricopter::LoopOutput out_;
  SitlFigures figures_;
  std::uint8_t buf_[tricopter::sitl::kMaxDatagram + 1] = {};  // received datagrams
  std::uint8_t out_buf_[tricopter::sitl::kMaxDatagram] = {};   // the datagram last sent (a retransmission resends it)
};

}  // namespace nmpc::sim
