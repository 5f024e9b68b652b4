// The flight computer's end of the split cascade's serial link
// (protocol/serial_frame.hpp, protocol/low_level_messages.hpp): a TCP client
// of the microcontroller's UART, which QEMU serves as a chardev socket
// (scripts/split_sitl.sh; on a vehicle this would be the UART's tty).
//
// exchange() sends one sample's LowLevelInput and waits for the answer with
// the same sequence number until a deadline. No answer by then, a closed
// connection, or `crc_limit` CRC failures in a row is a lost sample
// (FlightLoop::feedback_from_low_level(nullptr): the supervisor's business).
// Answers to earlier samples (late) and the MCU's own link-loss frames are
// counted and dropped. No allocation after open() (the round-trip times go
// into a buffer reserved there); POSIX only.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "protocol/low_level_messages.hpp"

namespace tricopter::fc {

struct McuLinkCounts {
  std::uint64_t sent = 0;           // input frames written
  std::uint64_t answered = 0;       // samples answered in time
  std::uint64_t timeouts = 0;       // samples without an answer by the deadline
  std::uint64_t crc_losses = 0;     // samples given up after crc_limit CRC failures in a row
  std::uint64_t disconnected = 0;   // samples lost because the connection was closed
  std::uint64_t late = 0;           // answers to an earlier sample (dropped)
  std::uint64_t mcu_link_lost_frames = 0;  // frames the MCU sent on its own timeout
};

class McuLink {
 public:
  McuLink() = default;
  ~McuLink();
  McuLink(const McuLink&) = delete;
  McuLink& operator=(const McuLink&) = delete;

  // "tcp:HOST:PORT"; connects, retrying until connect_timeout_s. false with a
  // message if it cannot. Reserves room for `rtt_capacity` round-trip times.
  bool open(const std::string& spec, double connect_timeout_s, std::size_t rtt_capacity, std::string* error);
  bool is_open() const { return fd_ >= 0; }

  // One sample: true and `reply` filled if the MCU answered by deadline_ns
  // (nmpc::now_ns()'s clock).
  bool exchange(const LowLevelInput& in, std::uint64_t deadline_ns, serial::McuReply& reply);

  int crc_limit = 3;

  const McuLinkCounts& counts() const { return counts_; }
  const serial::DeframerCounts& receive_counts() const { return deframer_.counts(); }
  const std::vector<double>& round_trip_us() const { return rtt_us_; }
  // The MCU's figures as of its last answer.
  const serial::McuReply& last_reply() const { return last_; }

 private:
  int fd_ = -1;
  std::uint16_t sequence_ = 0;
  serial::Deframer deframer_{serial::low_level_frame_spec};
  serial::McuReply last_;
  McuLinkCounts counts_;
  std::vector<double> rtt_us_;
};

}  // namespace tricopter::fc
