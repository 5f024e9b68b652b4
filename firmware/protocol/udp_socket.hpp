// A UDP socket on the loopback interface for the SITL link, shared by both
// ends (tricopter-fc and tricopter-sim --sitl). Linux/POSIX only.
//
// receive_until() waits with ppoll() against an absolute deadline on
// nmpc::now_ns()'s clock (CLOCK_MONOTONIC), so a caller's period is not stretched by the wait. No call
// allocates or throws; errors come back as return values.
#pragma once

#include <netinet/in.h>

#include <cstddef>
#include <cstdint>
#include <string>

namespace tricopter::sitl {

class UdpSocket {
 public:
  UdpSocket() = default;
  ~UdpSocket();
  UdpSocket(const UdpSocket&) = delete;
  UdpSocket& operator=(const UdpSocket&) = delete;

  // Binds host:port (port 0: any free port). false with a message on failure.
  bool open(const std::string& host, std::uint16_t port, std::string* error);
  void close();
  bool is_open() const { return fd_ >= 0; }
  std::uint16_t local_port() const;

  static constexpr long kTimeout = -1, kError = -2, kInterrupted = -3;
  // Waits for one datagram until now_ns() reaches deadline_ns (0: do not wait).
  // Returns its size, which may be 0 (an empty datagram); a datagram longer than
  // capacity fills buf and returns capacity + 1 ("too long"). kTimeout if none
  // came, kInterrupted if a signal ended the wait, kError on a socket error.
  // `from` is the sender; `arrival_ns`, if given, when the kernel received it
  // (its SO_TIMESTAMPNS stamp moved onto now_ns()'s clock; the read time where
  // the kernel gives none), so time spent queued counts as latency.
  long receive_until(std::uint64_t deadline_ns, std::uint8_t* buf, std::size_t capacity, sockaddr_in* from,
                     std::uint64_t* arrival_ns = nullptr);
  // Sends one datagram; false if the kernel refused it.
  bool send_to(const sockaddr_in& to, const std::uint8_t* buf, std::size_t size);

  // host:port -> address (dotted IPv4 or "localhost"); false if malformed.
  static bool resolve(const std::string& host, std::uint16_t port, sockaddr_in* out);

 private:
  int fd_ = -1;
};

}  // namespace tricopter::sitl
