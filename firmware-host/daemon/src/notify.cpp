#include "mt/daemon/notify.h"

#include <systemd/sd-daemon.h>

namespace mt::daemon {

bool notify_systemd(const std::string& state) { return sd_notify(0, state.c_str()) > 0; }

int64_t systemd_watchdog_ns() {
  uint64_t usec = 0;
  if (sd_watchdog_enabled(0, &usec) <= 0) return 0;
  return static_cast<int64_t>(usec) * 1000;
}

}  // namespace mt::daemon
