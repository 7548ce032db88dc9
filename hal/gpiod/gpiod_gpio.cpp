// libgpiod 1.6 back end of hal::Gpio (contract in mt/hal/gpiod_gpio.h and mt/hal/gpio.h).
#include "mt/hal/gpiod_gpio.h"

#include <gpiod.h>
#include <time.h>

#include <cerrno>

#include "mt/core/clock.h"
#include "mt/core/posix.h"

namespace mt::hal {
namespace {

std::string quoted(const std::string& s) { return "'" + s + "'"; }

std::string where(const std::string& chip, unsigned offset) {
  return "chip " + quoted(chip) + ", line " + std::to_string(offset);
}

// The one wrapper for libgpiod calls (STYLE.md §8). libgpiod 1.6 reports failure as -1 or NULL
// with errno set; this turns the errno of the call just made into an Error that names the call
// and its arguments. Call it before anything else can touch errno.
Error gpiod_error(const char* call, const std::string& args) {
  const int err = errno != 0 ? errno : EIO;
  return errno_error(call, args, err);
}

Status check_gpiod(int rc, const char* call, const std::string& args) {
  if (rc >= 0) return Status::Ok();
  return gpiod_error(call, args);
}

int64_t timespec_ns(const timespec& ts) {
  return static_cast<int64_t>(ts.tv_sec) * kNsPerSec + ts.tv_nsec;
}

// Kernel edge timestamps on the CLOCK_MONOTONIC scale (see the header: before Linux 5.7 the v1
// uAPI used CLOCK_REALTIME). A monotonic time is at most the uptime; a realtime one is decades.
int64_t edge_time_ns(const timespec& ts) {
  const int64_t t = timespec_ns(ts);
  const int64_t mono = monotonic_now_ns();
  constexpr int64_t kHour = 3600 * kNsPerSec;
  if (t <= mono + kHour) return t;
  timespec real{};
  clock_gettime(CLOCK_REALTIME, &real);
  return t - (timespec_ns(real) - mono);
}

}  // namespace

void GpiodChip::ChipCloser::operator()(gpiod_chip* chip) const { gpiod_chip_close(chip); }

void GpiodChip::LineReleaser::operator()(gpiod_line* line) const { gpiod_line_release(line); }

Expected<std::unique_ptr<GpiodChip>> GpiodChip::open(const std::string& chip) {
  if (chip.empty()) return Error(Errc::kInvalidArgument, "no GPIO chip named (empty string)");
  errno = 0;
  ChipPtr handle(gpiod_chip_open_lookup(chip.c_str()));
  if (!handle) {
    const int err = errno;
    Error error = gpiod_error("gpiod_chip_open_lookup", quoted(chip));
    if (err == ENOENT || err == 0) {
      return Error(Errc::kNotFound, "no GPIO chip " + quoted(chip) + ": " + error.message());
    }
    if (err == ENOTTY || err == ENODEV) {  // opened, but the ioctl says it is no GPIO chip
      return Error(Errc::kNotFound, quoted(chip) + " is not a GPIO chip: " + error.message());
    }
    return error.context("opening GPIO chip " + quoted(chip));
  }
  std::string name = gpiod_chip_name(handle.get());
  std::string label = gpiod_chip_label(handle.get());
  const unsigned num_lines = gpiod_chip_num_lines(handle.get());
  return std::unique_ptr<GpiodChip>(
      new GpiodChip(std::move(handle), std::move(name), std::move(label), num_lines));
}

GpiodChip::GpiodChip(ChipPtr chip, std::string name, std::string label, unsigned num_lines)
    : Gpio(MonotonicClock::instance()),
      name_(std::move(name)),
      label_(std::move(label)),
      num_lines_(num_lines),
      chip_(std::move(chip)) {}

GpiodChip::~GpiodChip() = default;

Expected<gpiod_line*> GpiodChip::get_line(unsigned offset) {
  errno = 0;
  gpiod_line* line = gpiod_chip_get_line(chip_.get(), offset);
  if (line == nullptr) return gpiod_error("gpiod_chip_get_line", where(name_, offset));
  return line;
}

Expected<bool> GpiodChip::do_request_input(unsigned offset, const std::string& label) {
  std::lock_guard lock(mu_);
  unsigned inputs = 0;
  for (const auto& [o, r] : lines_) inputs += r.input ? 1 : 0;
  if (inputs >= kMaxInputLines) {
    return Error(Errc::kNotSupported, "chip " + quoted(name_) + ": libgpiod 1.6 watches at most " +
                                          std::to_string(kMaxInputLines) + " input lines at once");
  }
  Expected<gpiod_line*> line = get_line(offset);
  if (!line) return line.error();
  MT_RETURN_IF_ERROR(check_gpiod(gpiod_line_request_both_edges_events(*line, label.c_str()),
                                 "gpiod_line_request_both_edges_events",
                                 where(name_, offset) + ", consumer " + quoted(label)));
  LinePtr requested(*line);
  const int value = gpiod_line_get_value(*line);
  MT_RETURN_IF_ERROR(check_gpiod(value, "gpiod_line_get_value", where(name_, offset)));
  lines_[offset] = Requested{std::move(requested), true};
  return value != 0;
}

Status GpiodChip::do_request_output(unsigned offset, const std::string& label, bool raw_initial) {
  std::lock_guard lock(mu_);
  Expected<gpiod_line*> line = get_line(offset);
  if (!line) return line.error();
  MT_RETURN_IF_ERROR(
      check_gpiod(gpiod_line_request_output(*line, label.c_str(), raw_initial ? 1 : 0),
                  "gpiod_line_request_output",
                  where(name_, offset) + ", consumer " + quoted(label) + ", value " +
                      (raw_initial ? "1" : "0")));
  lines_[offset] = Requested{LinePtr(*line), false};
  return Status::Ok();
}

void GpiodChip::do_release(unsigned offset) {
  std::lock_guard lock(mu_);
  auto it = lines_.find(offset);
  if (it == lines_.end()) return;
  if (waiting_ && it->second.input) retired_.push_back(std::move(it->second.line));
  lines_.erase(it);
}

Status GpiodChip::do_write_raw(unsigned offset, bool raw) {
  std::lock_guard lock(mu_);
  auto it = lines_.find(offset);
  if (it == lines_.end()) {
    return Error(Errc::kInternal, "gpiod back end: " + where(name_, offset) + " is not requested");
  }
  return check_gpiod(gpiod_line_set_value(it->second.line.get(), raw ? 1 : 0),
                     "gpiod_line_set_value", where(name_, offset) + ", value " + (raw ? "1" : "0"));
}

Status GpiodChip::do_wait_raw_edges(int64_t timeout_ns, std::vector<RawEdge>& out) {
  gpiod_line_bulk watched;
  gpiod_line_bulk_init(&watched);
  {
    std::lock_guard lock(mu_);
    for (const auto& [offset, r] : lines_) {
      if (r.input) gpiod_line_bulk_add(&watched, r.line.get());
    }
    waiting_ = watched.num_lines > 0;
  }
  if (watched.num_lines == 0) {
    MonotonicClock::instance().sleep_for(timeout_ns);
    return Status::Ok();
  }
  struct EndWait {  // hands back lines released during the wait, on every return
    GpiodChip& chip;
    ~EndWait() {
      std::lock_guard lock(chip.mu_);
      chip.waiting_ = false;
      chip.retired_.clear();
    }
  } end_wait{*this};

  timespec timeout{};
  timeout.tv_sec = static_cast<time_t>(timeout_ns / kNsPerSec);
  timeout.tv_nsec = static_cast<long>(timeout_ns % kNsPerSec);
  gpiod_line_bulk ready;
  gpiod_line_bulk_init(&ready);
  errno = 0;
  const int rc = gpiod_line_event_wait_bulk(&watched, &timeout, &ready);
  if (rc < 0 && errno == EINTR) return Status::Ok();  // a signal: the caller loops
  MT_RETURN_IF_ERROR(check_gpiod(rc, "gpiod_line_event_wait_bulk",
                                 "chip " + quoted(name_) + ", " +
                                     std::to_string(watched.num_lines) + " lines, timeout " +
                                     std::to_string(timeout_ns) + " ns"));
  for (unsigned i = 0; rc > 0 && i < ready.num_lines; ++i) {
    gpiod_line* line = ready.lines[i];
    const unsigned offset = gpiod_line_offset(line);
    gpiod_line_event events[16];
    errno = 0;
    const int n = gpiod_line_event_read_multiple(line, events, 16);
    MT_RETURN_IF_ERROR(check_gpiod(n, "gpiod_line_event_read_multiple", where(name_, offset)));
    for (int k = 0; k < n; ++k) {
      out.push_back(RawEdge{offset, events[k].event_type == GPIOD_LINE_EVENT_RISING_EDGE,
                            edge_time_ns(events[k].ts)});
    }
  }
  return Status::Ok();
}

void GpiodChip::do_close() {
  std::lock_guard lock(mu_);
  retired_.clear();
  lines_.clear();
  chip_.reset();
}

}  // namespace mt::hal
