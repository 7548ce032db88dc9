#include "mt/hostcommon/gpio_spec.h"

#include <algorithm>
#include <vector>

#include "mt/hal/gpiod_gpio.h"
#include "mt/sim/sim_gpio.h"

namespace mt::hostcommon {
namespace {

struct Registered {
  std::string spec;
  GpioMaker make;
};

std::vector<Registered>& registry() {
  static std::vector<Registered> r;
  return r;
}

Expected<std::unique_ptr<hal::Gpio>> make_sim_gpio(const std::string&,
                                                   const GpioSpecOptions& options) {
  sim::SimGpioChip::Options o;
  o.name = "meshtalkd-sim";
  o.num_lines = options.min_lines;
  o.idle_wait = sim::SimGpioChip::IdleWait::kBlock;
  auto chip = sim::SimGpioChip::create(o);
  if (!chip.ok()) return chip.error();
  return std::unique_ptr<hal::Gpio>(std::move(chip.value()));
}

}  // namespace

void register_gpio_chip(const std::string& spec, GpioMaker make) {
  auto& r = registry();
  auto it = std::find_if(r.begin(), r.end(), [&](const Registered& x) { return x.spec == spec; });
  if (it != r.end()) {
    it->make = make;
  } else {
    r.push_back({spec, make});
  }
}

void register_sim_gpio() { register_gpio_chip("sim", make_sim_gpio); }

Expected<std::unique_ptr<hal::Gpio>> make_gpio_chip(const std::string& spec,
                                                    const GpioSpecOptions& options) {
  if (spec == "none") return std::unique_ptr<hal::Gpio>();
  for (const Registered& r : registry())
    if (r.spec == spec) return r.make(spec, options);
  if (spec.rfind("gpiod:", 0) == 0 && spec.size() > 6) {
    auto chip = hal::GpiodChip::open(spec.substr(6));
    if (!chip.ok()) return chip.error();
    return std::unique_ptr<hal::Gpio>(std::move(chip.value()));
  }
  return Error(
      Errc::kInvalidArgument,
      "GPIO chip '" + spec + "': this program has no such back end (expected gpiod:CHIP or none)");
}

}  // namespace mt::hostcommon
