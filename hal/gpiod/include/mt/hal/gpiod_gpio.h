// hal::GpiodChip: the libgpiod 1.6 (character device, uAPI v1) back end of hal::Gpio.
//
// Implements the raw half of the contract in mt/hal/gpio.h; validation, active-low and
// debounce are the front door's. Input lines are requested for both-edge events
// (gpiod_line_request_both_edges_events) and watched together with gpiod_line_event_wait_bulk;
// output lines with gpiod_line_request_output. Each libgpiod failure becomes one Error naming
// the call, the chip and the line, with errno mapped as mt::errc_from_errno does (EBUSY: the
// line is held by another process → kBusy; EACCES → kPermissionDenied).
//
// Time: the clock is MonotonicClock. Edge timestamps are the kernel's, which the v1 uAPI takes
// from CLOCK_MONOTONIC since Linux 5.7 and from CLOCK_REALTIME before; a timestamp that is
// clearly on the realtime scale is moved to the monotonic one, so on old kernels edge times
// shift with any wall-clock step that happens between the edge and its reading.
//
// A line released while a wait_event() watches it stays requested until that wait returns (so
// that its file descriptor is not closed under the wait); requesting it again meanwhile is
// kBusy.
//
// Limits: at most kMaxInputLines (64, libgpiod's bulk limit) input lines at once; one more is
// kNotSupported. The kernel queues 16 events per line; a line bouncing faster than the event
// thread reads loses edges, which the debounce tolerates (every edge restarts the interval, and
// the level is the last edge's). Pull-up/down bias is not configured: the v1 flags need Linux
// 5.5, and our boards pull the switch lines in hardware.
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/hal/gpio.h"

struct gpiod_chip;
struct gpiod_line;

namespace mt::hal {

class GpiodChip final : public Gpio {
 public:
  static constexpr unsigned kMaxInputLines = 64;

  // Opens `chip` as gpiod_chip_open_lookup() reads it: a name ("gpiochip0"), a path
  // ("/dev/gpiochip0"), a number ("0") or the chip's label. kNotFound, with `chip` in the
  // message, when no such chip exists or the path is not a GPIO character device;
  // kPermissionDenied when the device node is not accessible; kInvalidArgument for "".
  static Expected<std::unique_ptr<GpiodChip>> open(const std::string& chip);
  ~GpiodChip() override;

  // The chip's label as the kernel reports it ("gpio-sim.0-node0", "pinctrl-bcm2711").
  const std::string& label() const { return label_; }

 private:
  struct ChipCloser {
    void operator()(gpiod_chip* chip) const;
  };
  struct LineReleaser {
    void operator()(gpiod_line* line) const;
  };
  using ChipPtr = std::unique_ptr<gpiod_chip, ChipCloser>;
  using LinePtr = std::unique_ptr<gpiod_line, LineReleaser>;
  struct Requested {
    LinePtr line;
    bool input = false;
  };

  GpiodChip(ChipPtr chip, std::string name, std::string label, unsigned num_lines);

  std::string do_name() const override { return name_; }
  unsigned do_line_count() const override { return num_lines_; }
  Expected<bool> do_request_input(unsigned offset, const std::string& label) override;
  Status do_request_output(unsigned offset, const std::string& label, bool raw_initial) override;
  void do_release(unsigned offset) override;
  Status do_write_raw(unsigned offset, bool raw) override;
  Status do_wait_raw_edges(int64_t timeout_ns, std::vector<RawEdge>& out) override;
  void do_close() override;

  Expected<gpiod_line*> get_line(unsigned offset);

  const std::string name_;
  const std::string label_;
  const unsigned num_lines_;
  ChipPtr chip_;   // declared before the lines, so that they are released before it closes
  std::mutex mu_;  // guards lines_, retired_ and waiting_ against the waiting thread
  std::map<unsigned, Requested> lines_;
  // Lines released while a wait watches them stay requested until the wait is over, so that
  // their file descriptors are not closed (or reused) under it.
  std::vector<LinePtr> retired_;
  bool waiting_ = false;
};

}  // namespace mt::hal
