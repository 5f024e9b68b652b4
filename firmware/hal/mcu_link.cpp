#include "hal/mcu_link.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <ctime>

#include "nmpc/clock.hpp"
#include "protocol/udp_socket.hpp"

namespace tricopter::fc {

McuLink::~McuLink() {
  if (fd_ >= 0) ::close(fd_);
}

bool McuLink::open(const std::string& spec, double connect_timeout_s, std::size_t rtt_capacity, std::string* error) {
  const std::size_t colon = spec.rfind(':');
  if (spec.rfind("tcp:", 0) != 0 || colon == std::string::npos || colon < 4) {
    *error = "--mcu '" + spec + "': expected tcp:HOST:PORT";
    return false;
  }
  const std::string host = spec.substr(4, colon - 4), port_text = spec.substr(colon + 1);
  char* end = nullptr;
  const long port = std::strtol(port_text.c_str(), &end, 10);
  sockaddr_in addr{};
  if (end == port_text.c_str() || *end != '\0' || port < 1 || port > 65535 ||
      !sitl::UdpSocket::resolve(host, static_cast<std::uint16_t>(port), &addr)) {
    *error = "--mcu '" + spec + "': expected tcp:HOST:PORT (dotted IPv4 or localhost)";
    return false;
  }
  const std::uint64_t give_up = nmpc::now_ns() + static_cast<std::uint64_t>(connect_timeout_s * 1e9);
  for (;;) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    if (fd_ < 0) {
      *error = std::string("socket: ") + std::strerror(errno);
      return false;
    }
    if (::connect(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) == 0) break;
    const int e = errno;
    ::close(fd_);
    fd_ = -1;
    if (nmpc::now_ns() >= give_up) {
      *error = "--mcu " + spec + ": connect: " + std::strerror(e);
      return false;
    }
    const timespec pause{0, 50000000};  // the MCU's QEMU may still be starting
    nanosleep(&pause, nullptr);
  }
  const int one = 1;
  (void)::setsockopt(fd_, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
  (void)::fcntl(fd_, F_SETFL, ::fcntl(fd_, F_GETFL) | O_NONBLOCK);
  rtt_us_.reserve(rtt_capacity);
  return true;
}

bool McuLink::exchange(const LowLevelInput& in, std::uint64_t deadline_ns, serial::McuReply& reply) {
  if (fd_ < 0) {
    ++counts_.disconnected;
    return false;
  }
  const std::uint16_t seq = ++sequence_;
  std::uint8_t frame[serial::kMaxFrame];
  const std::size_t size = serial::encode(seq, in, frame, sizeof frame);
  const std::uint64_t t0 = nmpc::now_ns();
  for (std::size_t done = 0; done < size;) {
    const ssize_t n = ::send(fd_, frame + done, size - done, MSG_NOSIGNAL);
    if (n > 0) {
      done += static_cast<std::size_t>(n);
    } else if (n < 0 && (errno == EAGAIN || errno == EINTR)) {
      pollfd p{fd_, POLLOUT, 0};
      (void)::poll(&p, 1, 1);
      if (nmpc::now_ns() >= deadline_ns) {
        ++counts_.timeouts;
        return false;
      }
    } else {
      ::close(fd_);
      fd_ = -1;
      ++counts_.disconnected;
      return false;
    }
  }
  ++counts_.sent;
  const std::uint32_t crc_before = deframer_.crc_rejects_in_row();
  std::uint8_t buf[512];
  for (;;) {
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n == 0 || (n < 0 && errno != EAGAIN && errno != EINTR)) {
      ::close(fd_);
      fd_ = -1;
      ++counts_.disconnected;
      return false;
    }
    // The whole chunk: frames after the answer (the MCU's link-loss frames)
    // are counted now, not lost with the chunk.
    bool answered = false;
    for (ssize_t i = 0; i < n; ++i) {
      deframer_.push(buf[i]);
      serial::Frame f;
      while (deframer_.pop(f)) {
        serial::McuReply r;
        if (!serial::decode(f, r)) continue;
        last_ = r;
        if (r.mcu_flags & serial::kMcuLinkLost) {
          ++counts_.mcu_link_lost_frames;
        } else if (f.sequence == seq && !answered) {
          reply = r;
          answered = true;
          ++counts_.answered;
          const double rtt = 1e-3 * static_cast<double>(nmpc::now_ns() - t0);
          if (rtt_us_.size() < rtt_us_.capacity()) rtt_us_.push_back(rtt);
        } else {
          ++counts_.late;
        }
      }
    }
    if (answered) return true;
    if (deframer_.crc_rejects_in_row() >= crc_before + static_cast<std::uint32_t>(crc_limit)) {
      ++counts_.crc_losses;
      return false;
    }
    const std::uint64_t now = nmpc::now_ns();
    if (now >= deadline_ns) {
      ++counts_.timeouts;
      return false;
    }
    if (n < 0) {
      pollfd p{fd_, POLLIN, 0};
      const std::uint64_t left_ns = deadline_ns - now;
      const timespec ts{static_cast<time_t>(left_ns / 1000000000u), static_cast<long>(left_ns % 1000000000u)};
      (void)::ppoll(&p, 1, &ts, nullptr);
    }
  }
}

}  // namespace tricopter::fc
