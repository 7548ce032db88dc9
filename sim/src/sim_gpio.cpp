// The simulated GPIO chip: raw levels, line ownership and a queue of raw edges (contract in
// mt/sim/sim_gpio.h). Validation, active-low and debounce are hal::Gpio's front door.
#include "mt/sim/sim_gpio.h"

#include <algorithm>
#include <chrono>

namespace mt::sim {

Expected<std::unique_ptr<SimGpioChip>> SimGpioChip::create(Options options) {
  if (options.name.empty()) {
    return Error(Errc::kInvalidArgument, "simulated GPIO chip needs a name");
  }
  if (options.num_lines == 0 || options.num_lines > kMaxLines) {
    return Error(Errc::kInvalidArgument, "simulated GPIO chip '" + options.name +
                                             "': " + std::to_string(options.num_lines) +
                                             " lines is out of range (1.." +
                                             std::to_string(kMaxLines) + ")");
  }
  Clock& clock = options.clock != nullptr ? *options.clock : MonotonicClock::instance();
  return std::unique_ptr<SimGpioChip>(new SimGpioChip(std::move(options), clock));
}

SimGpioChip::SimGpioChip(Options options, Clock& clock)
    : hal::Gpio(clock),
      name_(std::move(options.name)),
      sim_clock_(clock),
      idle_wait_(options.idle_wait),
      lines_(options.num_lines) {}

SimGpioChip::~SimGpioChip() = default;

Expected<bool> SimGpioChip::do_request_input(unsigned offset, const std::string& label) {
  std::lock_guard lock(mu_);
  Line& line = lines_[offset];  // free: the front door checked
  line.use = Use::kInput;
  line.label = label;
  return line.raw_level;
}

Status SimGpioChip::do_request_output(unsigned offset, const std::string& label, bool raw_initial) {
  std::lock_guard lock(mu_);
  Line& line = lines_[offset];  // free: the front door checked
  line.use = Use::kOutput;
  line.label = label;
  line.raw_level = raw_initial;
  line.writes = 0;
  return Status::Ok();
}

void SimGpioChip::do_release(unsigned offset) {
  std::lock_guard lock(mu_);
  Line& line = lines_[offset];
  line.use = Use::kFree;
  line.label.clear();
  std::erase_if(edges_, [offset](const RawEdge& e) { return e.offset == offset; });
}

Status SimGpioChip::do_write_raw(unsigned offset, bool raw) {
  std::lock_guard lock(mu_);
  lines_[offset].raw_level = raw;
  ++lines_[offset].writes;
  return Status::Ok();
}

Status SimGpioChip::do_wait_raw_edges(int64_t timeout_ns, std::vector<RawEdge>& out) {
  std::unique_lock lock(mu_);
  const int64_t deadline = sim_clock_.now_ns() + timeout_ns;
  for (;;) {
    if (closed_) return Error(Errc::kClosed, "simulated GPIO chip '" + name_ + "' is closed");
    if (!edges_.empty()) {
      out.insert(out.end(), edges_.begin(), edges_.end());
      edges_.clear();
      return Status::Ok();
    }
    const int64_t now = sim_clock_.now_ns();
    if (now >= deadline) return Status::Ok();
    if (idle_wait_ == IdleWait::kSleepOnClock) {
      lock.unlock();
      sim_clock_.sleep_until(deadline);
      lock.lock();
      continue;
    }
    edge_cv_.wait_for(lock, std::chrono::nanoseconds(std::min(deadline - now, kRecheckNs)));
  }
}

void SimGpioChip::do_close() {
  std::lock_guard lock(mu_);
  closed_ = true;
  for (Line& line : lines_) {
    line.use = Use::kFree;
    line.label.clear();
  }
  edges_.clear();
  edge_cv_.notify_all();
}

Status SimGpioChip::apply_external(unsigned offset, bool raw_level) {
  std::lock_guard lock(mu_);
  if (offset >= lines_.size()) {
    return Error(Errc::kInvalidArgument, "line offset " + std::to_string(offset) +
                                             " is out of range: chip '" + name_ + "' has " +
                                             std::to_string(lines_.size()) + " lines");
  }
  Line& line = lines_[offset];
  if (line.use == Use::kOutput) {
    return Error(Errc::kInvalidArgument, "line " + std::to_string(offset) + " of chip '" + name_ +
                                             "' is an output; the chip drives it");
  }
  if (line.raw_level == raw_level) return Status::Ok();
  line.raw_level = raw_level;
  if (line.use == Use::kInput) {
    if (edges_.size() >= kMaxQueuedEdges) edges_.pop_front();
    edges_.push_back(RawEdge{offset, raw_level, sim_clock_.now_ns()});
    edge_cv_.notify_all();
  }
  return Status::Ok();
}

}  // namespace mt::sim
