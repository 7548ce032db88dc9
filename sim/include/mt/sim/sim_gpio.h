// sim::SimGpioChip: a simulated GPIO chip with N lines, a full hal::Gpio (STYLE.md §4). Tests
// and `meshtalkd --sim` drive its input lines and watch its outputs through SimGpioBackdoor
// (mt/sim/sim_gpio_backdoor.h); the daemon sees only the hal::Gpio interface.
//
// Everything the front door does (validation, active-low, debounce) is hal::Gpio's; this class
// only keeps raw levels, who holds which line, and a queue of raw edges stamped with the clock.
//
// Time. Timeouts and debounce deadlines are measured on the clock given in Options, and raw
// edges are stamped with it. When a wait finds no raw edge it must let time pass until its
// deadline (the caller's timeout or the next debounce deadline, whichever is first), and how it
// does that is chosen by Options::idle_wait, to suit the clock:
//   kBlock         blocks on a condition variable; a backdoor edge wakes it at once, and it
//                  rechecks the clock at least every kRecheckNs of real time, so a deadline
//                  passes when the clock gets there. Use with MonotonicClock, or with
//                  SimulatedClock kManual where a test advances the clock (a deadline passes
//                  only when the test advances the clock past it).
//   kSleepOnClock  calls clock.sleep_until(deadline). With SimulatedClock kFastForward time jumps
//                  there at once, so a wait never blocks and a single-threaded test runs the
//                  debounce deterministically in no real time. An edge injected by another
//                  thread meanwhile is returned by the next wait. Do not use it with
//                  MonotonicClock (it would sleep through injected edges).
// With a kFastForward clock use kSleepOnClock: under kBlock nobody would move the clock and a
// wait would never end.
//
// Raw edges queue up to kMaxQueuedEdges; beyond that the oldest are dropped, as a kernel's
// event FIFO overflows.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "mt/core/clock.h"
#include "mt/core/error.h"
#include "mt/hal/gpio.h"

namespace mt::sim {

class SimGpioBackdoor;

class SimGpioChip final : public hal::Gpio {
 public:
  enum class IdleWait { kBlock, kSleepOnClock };
  static constexpr unsigned kMaxLines = 1024;
  static constexpr std::size_t kMaxQueuedEdges = 1024;
  static constexpr int64_t kRecheckNs = 2 * kNsPerMs;

  struct Options {
    std::string name = "gpio-sim0";
    unsigned num_lines = 8;  // 1 .. kMaxLines
    Clock* clock = nullptr;  // nullptr: MonotonicClock; otherwise must outlive the chip
    IdleWait idle_wait = IdleWait::kBlock;
  };

  // kInvalidArgument for an empty name or a line count out of range. All lines start free and
  // low.
  static Expected<std::unique_ptr<SimGpioChip>> create(Options options);
  ~SimGpioChip() override;

 private:
  friend class SimGpioBackdoor;
  enum class Use { kFree, kInput, kOutput };
  struct Line {
    Use use = Use::kFree;
    std::string label;
    bool raw_level = false;  // outputs: driven by the chip; otherwise: applied from outside
    uint64_t writes = 0;
  };

  SimGpioChip(Options options, Clock& clock);

  std::string do_name() const override { return name_; }
  unsigned do_line_count() const override { return static_cast<unsigned>(lines_.size()); }
  Expected<bool> do_request_input(unsigned offset, const std::string& label) override;
  Status do_request_output(unsigned offset, const std::string& label, bool raw_initial) override;
  void do_release(unsigned offset) override;
  Status do_write_raw(unsigned offset, bool raw) override;
  Status do_wait_raw_edges(int64_t timeout_ns, std::vector<RawEdge>& out) override;
  void do_close() override;

  // For the backdoor: applies an outside level, queueing an edge if the line is a watched input.
  Status apply_external(unsigned offset, bool raw_level);

  const std::string name_;
  Clock& sim_clock_;
  const IdleWait idle_wait_;
  mutable std::mutex mu_;
  std::condition_variable edge_cv_;
  std::vector<Line> lines_;  // size fixed at construction
  std::deque<RawEdge> edges_;
  bool closed_ = false;
};

}  // namespace mt::sim
