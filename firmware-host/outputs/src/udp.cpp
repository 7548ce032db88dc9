// A UDP destination that never blocks. Contract: include/mt/outputs/udp.h.
#include "mt/outputs/udp.h"

#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

namespace mt::outputs {

Expected<UdpDestination> UdpDestination::open(const std::string& address, int port,
                                              const std::string& what) {
  if (port < 1 || port > 65535)
    return Error(Errc::kInvalidArgument,
                 what + ": port " + std::to_string(port) + " is not in 1..65535");
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_DGRAM;
  addrinfo* found = nullptr;
  const std::string service = std::to_string(port);
  if (const int rc = ::getaddrinfo(address.c_str(), service.c_str(), &hints, &found); rc != 0)
    return Error(Errc::kInvalidArgument,
                 what + ": address '" + address + "' does not resolve: " + gai_strerror(rc));
  UdpDestination d;
  int err = 0;
  for (addrinfo* a = found; a != nullptr; a = a->ai_next) {
    const int fd =
        ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC | SOCK_NONBLOCK, a->ai_protocol);
    if (fd < 0) {
      err = errno;
      continue;
    }
    // Connected: every send goes there, and a closed local port reports ECONNREFUSED.
    if (::connect(fd, a->ai_addr, a->ai_addrlen) != 0) {
      err = errno;
      ::close(fd);
      continue;
    }
    d.fd_ = UniqueFd(fd);
    break;
  }
  ::freeaddrinfo(found);
  if (!d.fd_.valid())
    return errno_error("socket/connect", what + " " + address + ":" + service, err);
  d.description_ =
      (address.find(':') != std::string::npos ? "[" + address + "]" : address) + ":" + service;
  return d;
}

bool UdpDestination::send(std::span<const uint8_t> datagram) {
  const ssize_t n =
      ::send(fd_.get(), datagram.data(), datagram.size(), MSG_DONTWAIT | MSG_NOSIGNAL);
  if (n == static_cast<ssize_t>(datagram.size())) {
    ++sent_;
    return true;
  }
  ++dropped_;
  return false;
}

}  // namespace mt::outputs
