#include "protocol/udp_socket.hpp"

#include "nmpc/clock.hpp"

#include <arpa/inet.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>

namespace tricopter::sitl {

UdpSocket::~UdpSocket() { close(); }

void UdpSocket::close() {
  if (fd_ >= 0) ::close(fd_);
  fd_ = -1;
}

bool UdpSocket::resolve(const std::string& host, std::uint16_t port, sockaddr_in* out) {
  std::memset(out, 0, sizeof *out);
  out->sin_family = AF_INET;
  out->sin_port = htons(port);
  const char* h = host == "localhost" ? "127.0.0.1" : host.c_str();
  return inet_pton(AF_INET, h, &out->sin_addr) == 1;
}

bool UdpSocket::open(const std::string& host, std::uint16_t port, std::string* error) {
  close();
  sockaddr_in addr{};
  if (!resolve(host, port, &addr)) {
    if (error) *error = "not an IPv4 address: " + host;
    return false;
  }
  fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  if (fd_ < 0) {
    if (error) *error = std::string("socket: ") + std::strerror(errno);
    return false;
  }
  // Room for bursts (a flood of bad packets must not push out the good ones):
  // 4 MiB, past net.core.rmem_max where the process may (root).
  const int bytes = 4 << 20;
  if (setsockopt(fd_, SOL_SOCKET, SO_RCVBUFFORCE, &bytes, sizeof bytes) != 0) {
    setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &bytes, sizeof bytes);
  }
  const int on = 1;  // kernel receive stamps, for the latency of queued datagrams
  setsockopt(fd_, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof on);
  if (::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof addr) != 0) {
    if (error) *error = "bind " + host + ":" + std::to_string(port) + ": " + std::strerror(errno);
    close();
    return false;
  }
  return true;
}

std::uint16_t UdpSocket::local_port() const {
  sockaddr_in addr{};
  socklen_t len = sizeof addr;
  if (fd_ < 0 || getsockname(fd_, reinterpret_cast<sockaddr*>(&addr), &len) != 0) return 0;
  return ntohs(addr.sin_port);
}

long UdpSocket::receive_until(std::uint64_t deadline_ns, std::uint8_t* buf, std::size_t capacity, sockaddr_in* from,
                              std::uint64_t* arrival_ns) {
  if (fd_ < 0) return kError;
  for (;;) {
    iovec iov{buf, capacity};
    alignas(cmsghdr) unsigned char control[CMSG_SPACE(sizeof(timespec))];
    msghdr msg{};
    msg.msg_name = from;
    msg.msg_namelen = sizeof(sockaddr_in);
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control;
    msg.msg_controllen = sizeof control;
    // MSG_TRUNC: the return value is the datagram's real length.
    const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT | MSG_TRUNC);
    if (n >= 0) {
      if (arrival_ns) {
        const std::uint64_t now = nmpc::now_ns();
        *arrival_ns = now;
        for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
          if (c->cmsg_level != SOL_SOCKET || c->cmsg_type != SCM_TIMESTAMPNS) continue;
          timespec stamp{}, real{};
          std::memcpy(&stamp, CMSG_DATA(c), sizeof stamp);
          clock_gettime(CLOCK_REALTIME, &real);
          const double queued_ns = 1e9 * static_cast<double>(real.tv_sec - stamp.tv_sec) +
                                   static_cast<double>(real.tv_nsec - stamp.tv_nsec);
          if (queued_ns > 0.0 && queued_ns < 1e9) *arrival_ns = now - static_cast<std::uint64_t>(queued_ns);
        }
      }
      return n > static_cast<ssize_t>(capacity) ? static_cast<long>(capacity) + 1 : static_cast<long>(n);
    }
    if (errno == EINTR) return kInterrupted;
    if (errno != EAGAIN && errno != EWOULDBLOCK) return kError;
    const std::uint64_t now = nmpc::now_ns();
    if (deadline_ns == 0 || now >= deadline_ns) return kTimeout;
    const std::uint64_t wait = deadline_ns - now;
    timespec ts{static_cast<time_t>(wait / 1000000000ull), static_cast<long>(wait % 1000000000ull)};
    pollfd p{fd_, POLLIN, 0};
    if (::ppoll(&p, 1, &ts, nullptr) < 0) return errno == EINTR ? kInterrupted : kError;
  }
}

bool UdpSocket::send_to(const sockaddr_in& to, const std::uint8_t* buf, std::size_t size) {
  if (fd_ < 0) return false;
  for (;;) {
    const ssize_t n = ::sendto(fd_, buf, size, 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
    if (n == static_cast<ssize_t>(size)) return true;
    if (n < 0 && errno == EINTR) continue;
    return false;
  }
}

}  // namespace tricopter::sitl
