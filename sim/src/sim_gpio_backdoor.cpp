// Test controls of the simulated GPIO chip (contract in mt/sim/sim_gpio_backdoor.h).
#include "mt/sim/sim_gpio_backdoor.h"

namespace mt::sim {

Status SimGpioBackdoor::set_input(unsigned offset, bool level) {
  return chip_.apply_external(offset, level);
}

Status SimGpioBackdoor::inject_bounce(unsigned offset, bool final_level, int glitches,
                                      int64_t interval_ns) {
  if (glitches < 0 || interval_ns < 0) {
    return Error(Errc::kInvalidArgument, "inject_bounce: glitches (" + std::to_string(glitches) +
                                             ") and interval (" + std::to_string(interval_ns) +
                                             " ns) must not be negative");
  }
  MT_RETURN_IF_ERROR(chip_.apply_external(offset, final_level));
  for (int i = 0; i < glitches; ++i) {
    chip_.sim_clock_.sleep_for(interval_ns);
    MT_RETURN_IF_ERROR(chip_.apply_external(offset, !final_level));
    chip_.sim_clock_.sleep_for(interval_ns);
    MT_RETURN_IF_ERROR(chip_.apply_external(offset, final_level));
  }
  return Status::Ok();
}

Expected<SimGpioBackdoor::LineState> SimGpioBackdoor::line(unsigned offset) const {
  std::lock_guard lock(chip_.mu_);
  if (offset >= chip_.lines_.size()) {
    return Error(Errc::kInvalidArgument, "line offset " + std::to_string(offset) +
                                             " is out of range: chip '" + chip_.name_ + "' has " +
                                             std::to_string(chip_.lines_.size()) + " lines");
  }
  const SimGpioChip::Line& l = chip_.lines_[offset];
  LineState state;
  state.use = l.use;
  state.label = l.label;
  state.raw_level = l.raw_level;
  state.writes = l.writes;
  return state;
}

}  // namespace mt::sim
