// The Gpio front door: validation, active-low inversion and software debounce, once for every
// back end (contract in mt/hal/gpio.h).
#include "mt/hal/gpio.h"

#include <algorithm>
#include <limits>

#include "mt/core/log.h"

namespace mt::hal {
namespace {

std::string quoted(const std::string& s) { return "'" + s + "'"; }

}  // namespace

std::string Gpio::name() const { return do_name(); }

unsigned Gpio::line_count() const { return do_line_count(); }

std::string Gpio::line_name(unsigned offset) const {
  return "line " + std::to_string(offset) + " of chip " + quoted(do_name());
}

Status Gpio::check_open() const {
  if (closed_) return Error(Errc::kClosed, "GPIO chip " + quoted(do_name()) + " is closed");
  return Status::Ok();
}

Status Gpio::check_new(unsigned offset, const std::string& label) {
  const unsigned count = do_line_count();
  if (offset >= count) {
    return Error(Errc::kInvalidArgument, "line offset " + std::to_string(offset) +
                                             " is out of range: chip " + quoted(do_name()) +
                                             " has " + std::to_string(count) + " lines (0.." +
                                             std::to_string(count == 0 ? 0 : count - 1) + ")");
  }
  if (auto it = lines_.find(offset); it != lines_.end()) {
    return Error(Errc::kBusy,
                 line_name(offset) + " is already requested (as " + quoted(it->second.label) + ")");
  }
  if (label.size() > kMaxLabelLength) {
    return Error(Errc::kInvalidArgument, "label " + quoted(label) + " for " + line_name(offset) +
                                             " is longer than " + std::to_string(kMaxLabelLength) +
                                             " characters");
  }
  return Status::Ok();
}

Expected<Gpio::Line*> Gpio::find(LineId line, const char* what) {
  MT_RETURN_IF_ERROR(check_open());
  auto it = lines_.find(line.offset);
  if (it == lines_.end()) {
    return Error(Errc::kInvalidArgument,
                 std::string(what) + ": " + line_name(line.offset) + " is not requested");
  }
  return &it->second;
}

Expected<LineId> Gpio::request_input(const InputConfig& config) {
  std::lock_guard lock(mu_);
  MT_RETURN_IF_ERROR(check_open());
  MT_RETURN_IF_ERROR(check_new(config.offset, config.label));
  if (config.debounce_ns < 0 || config.debounce_ns > kMaxDebounceNs) {
    return Error(Errc::kInvalidArgument, "debounce of " + std::to_string(config.debounce_ns) +
                                             " ns for " + line_name(config.offset) +
                                             " is out of range (0.." +
                                             std::to_string(kMaxDebounceNs) + " ns)");
  }
  Expected<bool> raw = do_request_input(config.offset, config.label);
  if (!raw) return raw.error();
  Line line;
  line.output = false;
  line.active_low = config.active_low;
  line.debounce_ns = config.debounce_ns;
  line.label = config.label;
  line.stable_raw = *raw;
  line.last_raw = *raw;
  line.last_change_ns = clock_.now_ns();
  lines_.emplace(config.offset, std::move(line));
  return LineId{config.offset};
}

Expected<LineId> Gpio::request_output(const OutputConfig& config) {
  std::lock_guard lock(mu_);
  MT_RETURN_IF_ERROR(check_open());
  MT_RETURN_IF_ERROR(check_new(config.offset, config.label));
  const bool raw = config.initial_value != config.active_low;
  MT_RETURN_IF_ERROR(do_request_output(config.offset, config.label, raw));
  Line line;
  line.output = true;
  line.active_low = config.active_low;
  line.label = config.label;
  line.stable_raw = raw;
  line.last_raw = raw;
  line.last_change_ns = clock_.now_ns();
  lines_.emplace(config.offset, std::move(line));
  return LineId{config.offset};
}

Status Gpio::release(LineId line) {
  std::lock_guard lock(mu_);
  Expected<Line*> found = find(line, "release");
  if (!found) return found.error();
  do_release(line.offset);
  lines_.erase(line.offset);
  return Status::Ok();
}

Expected<bool> Gpio::get(LineId line) {
  std::unique_lock lock(mu_);
  Expected<Line*> found = find(line, "get");
  if (!found) return found.error();
  if ((*found)->output) return (*found)->stable_raw != (*found)->active_low;
  MT_RETURN_IF_ERROR(pump_if_idle(lock));
  mature_until(clock_.now_ns());
  // The pump ran without the mutex; look the line up again in case it was released meanwhile.
  found = find(line, "get");
  if (!found) return found.error();
  return (*found)->stable_raw != (*found)->active_low;
}

Status Gpio::set(LineId line, bool value) {
  std::lock_guard lock(mu_);
  Expected<Line*> found = find(line, "set");
  if (!found) return found.error();
  Line& l = **found;
  if (!l.output) {
    return Error(Errc::kInvalidArgument,
                 "set: " + line_name(line.offset) + " is an input; only outputs can be set");
  }
  const bool raw = value != l.active_low;
  MT_RETURN_IF_ERROR(do_write_raw(line.offset, raw));
  l.stable_raw = raw;
  l.last_raw = raw;
  return Status::Ok();
}

Status Gpio::pump_if_idle(std::unique_lock<std::mutex>& lock) {
  if (pumping_) return Status::Ok();  // the waiting thread takes the edges in
  pumping_ = true;
  edge_buffer_.clear();
  lock.unlock();
  Status st = do_wait_raw_edges(0, edge_buffer_);
  lock.lock();
  pumping_ = false;
  pump_cv_.notify_all();
  MT_RETURN_IF_ERROR(check_open());
  MT_RETURN_IF_ERROR(st);
  feed(edge_buffer_);
  return Status::Ok();
}

Expected<std::optional<GpioEvent>> Gpio::wait_event(int64_t timeout_ns) {
  std::unique_lock lock(mu_);
  MT_RETURN_IF_ERROR(check_open());
  if (timeout_ns < 0 || timeout_ns > kMaxWaitNs) {
    return Error(Errc::kInvalidArgument, "wait_event: timeout of " + std::to_string(timeout_ns) +
                                             " ns is out of range (0.." +
                                             std::to_string(kMaxWaitNs) + " ns)");
  }
  pump_cv_.wait(lock, [&] { return !pumping_ || closed_; });
  MT_RETURN_IF_ERROR(check_open());
  pumping_ = true;
  struct PumpToken {  // gives the pump back on every return; `lock` is held then
    Gpio& gpio;
    ~PumpToken() {
      gpio.pumping_ = false;
      gpio.pump_cv_.notify_all();
    }
  } token{*this};

  const int64_t deadline = clock_.now_ns() + timeout_ns;
  for (bool polled = false;; polled = true) {
    const int64_t now = clock_.now_ns();
    mature_until(now);
    if (!events_.empty()) {
      GpioEvent event = events_.front();
      events_.pop_front();
      return std::optional<GpioEvent>(event);
    }
    if (now >= deadline && polled) return std::optional<GpioEvent>();
    // Wake for the first debounce deadline too, so that a settled level is reported on time
    // even when no further raw edge comes. The device is asked at least once, so that a
    // timeout of 0 polls it.
    const int64_t wake = std::min(deadline, next_maturity_ns());
    edge_buffer_.clear();
    lock.unlock();
    Status st = do_wait_raw_edges(std::max<int64_t>(0, wake - now), edge_buffer_);
    lock.lock();
    MT_RETURN_IF_ERROR(check_open());
    MT_RETURN_IF_ERROR(st);
    feed(edge_buffer_);
  }
}

void Gpio::close() {
  std::lock_guard lock(mu_);
  if (closed_) return;
  for (const auto& [offset, line] : lines_) do_release(offset);
  lines_.clear();
  events_.clear();
  do_close();
  closed_ = true;
  pump_cv_.notify_all();
}

void Gpio::feed(std::vector<RawEdge>& edges) {
  std::stable_sort(edges.begin(), edges.end(), [](const RawEdge& a, const RawEdge& b) {
    return a.timestamp_ns < b.timestamp_ns;
  });
  for (const RawEdge& edge : edges) {
    auto it = lines_.find(edge.offset);
    if (it == lines_.end() || it->second.output) continue;  // released since the device saw it
    // Whatever was stable for its interval before this edge is reported first, so that
    // events of all lines come out in the order they became stable.
    mature_until(edge.timestamp_ns);
    Line& line = it->second;
    line.last_raw = edge.level;
    line.last_change_ns = std::max(edge.timestamp_ns, line.last_change_ns);
  }
}

int64_t Gpio::next_maturity_ns() const {
  int64_t next = std::numeric_limits<int64_t>::max();
  for (const auto& [offset, line] : lines_) {
    if (line.pending()) next = std::min(next, line.last_change_ns + line.debounce_ns);
  }
  return next;
}

void Gpio::mature_until(int64_t t_ns) {
  for (;;) {
    Line* first = nullptr;
    unsigned first_offset = 0;
    int64_t first_at = std::numeric_limits<int64_t>::max();
    for (auto& [offset, line] : lines_) {
      if (!line.pending()) continue;
      const int64_t at = line.last_change_ns + line.debounce_ns;
      if (at <= t_ns && at < first_at) {
        first = &line;
        first_offset = offset;
        first_at = at;
      }
    }
    if (first == nullptr) return;
    first->stable_raw = first->last_raw;
    if (events_.size() >= kMaxQueuedEvents) {
      events_.pop_front();
      if (dropped_events_++ % kMaxQueuedEvents == 0) {
        MT_LOG(kWarn) << "GPIO chip '" << do_name() << "': event queue full, dropped "
                      << dropped_events_ << " oldest event(s) so far; is wait_event() called?";
      }
    }
    events_.push_back(GpioEvent{LineId{first_offset}, first->stable_raw != first->active_low,
                                first->last_change_ns});
  }
}

}  // namespace mt::hal
