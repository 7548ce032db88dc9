// Harnesses for the Gpio conformance suite: the simulated chip (through its backdoor) and the
// libgpiod chip on a gpio-sim device (through gpio-sim's sysfs attributes).
#include "gpio_harness.h"

#include <unistd.h>

#include <fstream>

#include "mt/hal/gpiod_gpio.h"
#include "mt/sim/sim_gpio.h"
#include "mt/sim/sim_gpio_backdoor.h"

namespace mt::test {
namespace {

// The sim chip on a fast-forward clock: every wait lets simulated time jump, so the suite's
// debounce intervals and timeouts cost no real time and the timestamps are exact.
class SimHarness final : public GpioHarness {
 public:
  static std::unique_ptr<GpioHarness> make(std::string* skip_reason) {
    auto harness = std::make_unique<SimHarness>();
    sim::SimGpioChip::Options options;
    options.name = "gpio-sim-test";
    options.num_lines = 8;
    options.clock = &harness->clock_;
    options.idle_wait = sim::SimGpioChip::IdleWait::kSleepOnClock;
    auto chip = sim::SimGpioChip::create(options);
    if (!chip) {
      *skip_reason = chip.error().to_string();  // cannot happen with these options
      return nullptr;
    }
    harness->chip_ = std::move(*chip);
    harness->backdoor_ = std::make_unique<sim::SimGpioBackdoor>(*harness->chip_);
    return harness;
  }

  hal::Gpio& gpio() override { return *chip_; }
  Clock& clock() override { return clock_; }
  Status drive(unsigned offset, bool level) override { return backdoor_->set_input(offset, level); }
  Status bounce(unsigned offset, bool final_level, int glitches, int64_t interval_ns) override {
    return backdoor_->inject_bounce(offset, final_level, glitches, interval_ns);
  }
  Expected<bool> output_level(unsigned offset) override {
    auto line = backdoor_->line(offset);
    if (!line) return line.error();
    return line->raw_level;
  }

 private:
  SimulatedClock clock_{SimulatedClock::Mode::kFastForward};
  std::unique_ptr<sim::SimGpioChip> chip_;
  std::unique_ptr<sim::SimGpioBackdoor> backdoor_;
};

// libgpiod on /dev/gpiochip0, only when that is a gpio-sim chip: its lines are driven from
// outside through /sys/bus/gpio/devices/gpiochip0/sim_gpioN/{pull,value}. A real chip is left
// alone, since the suite would toggle pins that are wired to something. Real time throughout.
class GpiodSimHarness final : public GpioHarness {
 public:
  static std::unique_ptr<GpioHarness> make(std::string* skip_reason) {
    const std::string dev = "/dev/gpiochip0";
    const std::string sysfs = "/sys/bus/gpio/devices/gpiochip0";
    if (::access(dev.c_str(), F_OK) != 0) {
      *skip_reason = "no " + dev +
                     " on this machine; the libgpiod back end's conformance run "
                     "needs a gpio-sim chip (modprobe gpio-sim, then configure one bank as "
                     "gpiochip0 with at least 4 lines)";
      return nullptr;
    }
    if (::access((sysfs + "/sim_gpio0/pull").c_str(), F_OK) != 0) {
      *skip_reason = dev +
                     " is not a gpio-sim chip; the suite drives inputs through gpio-sim's "
                     "sysfs attributes and does not toggle lines of real hardware";
      return nullptr;
    }
    auto chip = hal::GpiodChip::open(dev);
    if (!chip) {
      *skip_reason = "cannot open " + dev + ": " + chip.error().to_string();
      return nullptr;
    }
    if ((*chip)->line_count() < 4) {
      *skip_reason = dev + " has fewer than the 4 lines the suite uses";
      return nullptr;
    }
    auto harness = std::make_unique<GpiodSimHarness>();
    harness->sysfs_ = sysfs;
    harness->chip_ = std::move(*chip);
    for (unsigned offset = 0; offset < 4; ++offset) {  // every test starts with its pins low
      if (Status st = harness->drive(offset, false); !st.ok()) {
        *skip_reason = "cannot drive the gpio-sim lines: " + st.error().to_string();
        return nullptr;
      }
    }
    return harness;
  }

  hal::Gpio& gpio() override { return *chip_; }
  Clock& clock() override { return MonotonicClock::instance(); }
  Status drive(unsigned offset, bool level) override {
    std::ofstream pull(attribute(offset, "pull"));
    pull << (level ? "pull-up" : "pull-down") << std::flush;
    if (!pull) return Error(Errc::kIo, "cannot write " + attribute(offset, "pull"));
    return Status::Ok();
  }
  Status bounce(unsigned offset, bool final_level, int glitches, int64_t interval_ns) override {
    MT_RETURN_IF_ERROR(drive(offset, final_level));
    for (int i = 0; i < glitches; ++i) {
      clock().sleep_for(interval_ns);
      MT_RETURN_IF_ERROR(drive(offset, !final_level));
      clock().sleep_for(interval_ns);
      MT_RETURN_IF_ERROR(drive(offset, final_level));
    }
    return Status::Ok();
  }
  Expected<bool> output_level(unsigned offset) override {
    std::ifstream value(attribute(offset, "value"));
    int v = -1;
    value >> v;
    if (!value || (v != 0 && v != 1)) {
      return Error(Errc::kIo, "cannot read " + attribute(offset, "value"));
    }
    return v == 1;
  }

 private:
  std::string attribute(unsigned offset, const char* name) const {
    return sysfs_ + "/sim_gpio" + std::to_string(offset) + "/" + name;
  }

  std::string sysfs_;
  std::unique_ptr<hal::GpiodChip> chip_;
};

}  // namespace

std::vector<GpioBackend> gpio_backends() {
  return {GpioBackend{"sim", &SimHarness::make}, GpioBackend{"gpiod", &GpiodSimHarness::make}};
}

}  // namespace mt::test
