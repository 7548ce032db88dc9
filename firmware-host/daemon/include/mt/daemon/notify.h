// systemd notifications (sd_notify(3)) for a Type=notify service: READY=1, STATUS=...,
// WATCHDOG=1, STOPPING=1. Outside systemd (no NOTIFY_SOCKET) every call is a cheap no-op.
// Threads: any thread (meshtalkd sends them from its control thread only).
#pragma once

#include <cstdint>
#include <string>

namespace mt::daemon {

// Sends `state` ("READY=1\nSTATUS=capturing"); true when a service manager was notified.
bool notify_systemd(const std::string& state);

// How often the service manager wants WATCHDOG=1 (WatchdogSec, from WATCHDOG_USEC and
// WATCHDOG_PID), in ns; 0 when it does not.
int64_t systemd_watchdog_ns();

}  // namespace mt::daemon
