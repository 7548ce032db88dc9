#include "mt/core/clock.h"

#include <time.h>

#include <cerrno>

namespace mt {

int64_t monotonic_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * kNsPerSec + ts.tv_nsec;
}

MonotonicClock& MonotonicClock::instance() {
  static MonotonicClock clock;
  return clock;
}

int64_t MonotonicClock::now_ns() const { return monotonic_now_ns(); }

void MonotonicClock::sleep_until(int64_t t_ns) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(t_ns / kNsPerSec);
  ts.tv_nsec = static_cast<long>(t_ns % kNsPerSec);
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

SimulatedClock::SimulatedClock(Mode mode, int64_t start_ns) : mode_(mode), now_(start_ns) {}

void SimulatedClock::sleep_until(int64_t t_ns) {
  if (mode_ == Mode::kFastForward) {
    set(t_ns);
    return;
  }
  std::unique_lock lock(mu_);
  cv_.wait(lock, [&] { return now_.load(std::memory_order_acquire) >= t_ns; });
}

void SimulatedClock::advance(int64_t dt_ns) {
  {
    std::lock_guard lock(mu_);
    now_.fetch_add(dt_ns, std::memory_order_acq_rel);
  }
  cv_.notify_all();
}

void SimulatedClock::set(int64_t t_ns) {
  {
    std::lock_guard lock(mu_);
    int64_t cur = now_.load(std::memory_order_acquire);
    while (cur < t_ns && !now_.compare_exchange_weak(cur, t_ns, std::memory_order_acq_rel)) {
    }
  }
  cv_.notify_all();
}

}  // namespace mt
