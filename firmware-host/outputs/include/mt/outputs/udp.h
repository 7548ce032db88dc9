// A UDP destination that never blocks its caller (docs/avatars.md, "Senders"): the address is
// resolved once, when the sender is made (on the control thread), and every send is one
// non-blocking sendto(). A datagram the kernel will not take at once (EAGAIN: its buffer is
// full), or that fails (ECONNREFUSED: nobody listens on a local port; ENETUNREACH: no route) is
// counted as dropped, never retried, never waited for.
#pragma once

#include <cstdint>
#include <span>
#include <string>

#include "mt/core/error.h"
#include "mt/core/posix.h"

namespace mt::outputs {

class UdpDestination {
 public:
  // `address`: a numeric IPv4/IPv6 address or a host name (resolved now); `what` names the
  // sender in errors ("output.livelink"). kInvalidArgument for a port outside 1..65535 or an
  // address that does not resolve, kIo when no socket can be made.
  static Expected<UdpDestination> open(const std::string& address, int port,
                                       const std::string& what);

  // Sends one datagram; false (and counted as dropped) when it did not leave at once.
  bool send(std::span<const uint8_t> datagram);

  uint64_t sent() const { return sent_; }
  uint64_t dropped() const { return dropped_; }
  const std::string& description() const { return description_; }  // "127.0.0.1:11111"

 private:
  UniqueFd fd_;
  std::string description_;
  uint64_t sent_ = 0, dropped_ = 0;
};

}  // namespace mt::outputs
