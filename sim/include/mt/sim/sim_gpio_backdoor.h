// Test controls of sim::SimGpioChip (STYLE.md §4: a real implementation plus a backdoor, kept
// in its own header so that production code never includes it). The backdoor plays the world
// outside the chip: the switch or sensor wired to an input pin, and the eye on the LED.
//
// Thread-safe: a test may drive the backdoor on one thread while the daemon waits in
// Gpio::wait_event() on another; an injected edge wakes that wait at once (IdleWait::kBlock).
// The backdoor must not outlive its chip. Offsets are checked against the chip's line count
// (kInvalidArgument otherwise). All levels here are RAW pin levels, before active-low.
#pragma once

#include <cstdint>
#include <string>

#include "mt/core/error.h"
#include "mt/sim/sim_gpio.h"

namespace mt::sim {

class SimGpioBackdoor {
 public:
  explicit SimGpioBackdoor(SimGpioChip& chip) : chip_(chip) {}

  // Applies raw `level` to line `offset` from outside, as a signal wired to the pin would. If
  // the line is requested as an input and the level changes, a raw edge stamped with the
  // chip's clock is queued and a waiting wait_event() wakes. A free line keeps the level, and an
  // input request reads it. kInvalidArgument for an output line (the chip drives it).
  Status set_input(unsigned offset, bool level);

  // A contact bounce that settles at `final_level`: the level goes to final_level now, then
  // `glitches` times to !final_level and back, one change every `interval_ns` on the chip's
  // clock (which the call sleeps on, so with SimulatedClock kFastForward it returns at once,
  // with the clock 2 * glitches * interval_ns later; with kManual another thread must advance
  // the clock). The last raw edge is at the clock's time when the call returns.
  // kInvalidArgument for glitches < 0 or interval_ns < 0, and as set_input().
  Status inject_bounce(unsigned offset, bool final_level, int glitches, int64_t interval_ns);

  using Use = SimGpioChip::Use;  // kFree, kInput, kOutput
  struct LineState {
    Use use = Use::kFree;
    std::string label;       // the requester's label; empty when free
    bool raw_level = false;  // outputs: the level the chip drives; otherwise the applied level
    uint64_t writes = 0;     // writes to the output since it was requested (not counting the
                             // request's initial value)
  };
  Expected<LineState> line(unsigned offset) const;

 private:
  SimGpioChip& chip_;
};

}  // namespace mt::sim
