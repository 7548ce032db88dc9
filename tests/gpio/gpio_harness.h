// What the Gpio conformance suite needs from a back end besides hal::Gpio itself: a way to play
// the world outside the chip (drive input pins, look at output pins) and the clock the chip
// runs on. One harness per back end; all levels are raw pin levels.
#pragma once

#include <functional>
#include <memory>
#include <ostream>
#include <string>
#include <vector>

#include "mt/core/clock.h"
#include "mt/core/error.h"
#include "mt/hal/gpio.h"

namespace mt::test {

class GpioHarness {
 public:
  virtual ~GpioHarness() = default;
  virtual hal::Gpio& gpio() = 0;
  virtual Clock& clock() = 0;
  // Applies `level` to input pin `offset` from outside.
  virtual Status drive(unsigned offset, bool level) = 0;
  // A bounce settling at `final_level`, as sim::SimGpioBackdoor::inject_bounce describes: the
  // level goes to final_level, then `glitches` times away and back, one change per interval.
  virtual Status bounce(unsigned offset, bool final_level, int glitches, int64_t interval_ns) = 0;
  // The level the chip drives on output pin `offset`.
  virtual Expected<bool> output_level(unsigned offset) = 0;
};

struct GpioBackend {
  std::string name;
  // A fresh chip, or nullptr with *skip_reason saying why this back end cannot run here.
  std::function<std::unique_ptr<GpioHarness>(std::string* skip_reason)> make;
};

// gtest prints a parameter by its name.
inline void PrintTo(const GpioBackend& backend, std::ostream* os) { *os << backend.name; }

// The simulated chip always; the libgpiod chip where a gpio-sim chip is present.
std::vector<GpioBackend> gpio_backends();

}  // namespace mt::test
