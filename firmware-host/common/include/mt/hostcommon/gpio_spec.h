// Turns a GPIO chip description (gpio.chip / --gpio) into a chip, as audio_spec.h does for
// sources: "none" is no chip (nullptr), "gpiod:CHIP" libgpiod (hal::GpiodChip::open(CHIP)),
// and the back ends a program registers besides: meshtalkd's main() and the daemon's tests
// register the simulated chip, "sim" (register_sim_gpio), so that the daemon library that
// calls make_gpio_chip() never names a simulator.
//
// Threads: register from main() (or a test's set-up) before any thread calls make_gpio_chip().
#pragma once

#include <memory>
#include <string>

#include "mt/core/error.h"
#include "mt/hal/gpio.h"

namespace mt::hostcommon {

struct GpioSpecOptions {
  unsigned min_lines = 8;  // a simulated chip gets at least this many lines
};

using GpioMaker = Expected<std::unique_ptr<hal::Gpio>> (*)(const std::string& spec,
                                                           const GpioSpecOptions& options);

// Adds a back end for the spec `spec` exactly ("sim"); registering it again replaces it.
void register_gpio_chip(const std::string& spec, GpioMaker make);

// "sim": a sim::SimGpioChip named "meshtalkd-sim" on the monotonic clock, IdleWait::kBlock,
// options.min_lines lines, every input low.
void register_sim_gpio();

// nullptr for "none"; kNotFound naming the chip for a gpiod chip that is absent;
// kInvalidArgument naming the spec for one this program has no back end for.
Expected<std::unique_ptr<hal::Gpio>> make_gpio_chip(const std::string& spec,
                                                    const GpioSpecOptions& options);

}  // namespace mt::hostcommon
