// Time source for everything that paces itself (simulated devices, debounce, the daemon).
// All times are CLOCK_MONOTONIC nanoseconds, the clock the shared-memory segment's capture
// timestamps use, so that a reader in another process can compare them with its own clock.
#pragma once

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <mutex>

namespace mt {

class Clock {
 public:
  virtual ~Clock() = default;
  // Current time in ns. Thread-safe.
  virtual int64_t now_ns() const = 0;
  // Blocks the calling thread until now_ns() >= t_ns. Thread-safe.
  virtual void sleep_until(int64_t t_ns) = 0;
  void sleep_for(int64_t dt_ns) { sleep_until(now_ns() + dt_ns); }
};

// The real CLOCK_MONOTONIC. One shared instance; it holds no state.
class MonotonicClock final : public Clock {
 public:
  static MonotonicClock& instance();
  int64_t now_ns() const override;
  void sleep_until(int64_t t_ns) override;
};

// A clock that tests drive. In kFastForward mode sleep_until() jumps time forward at once,
// so a simulated minute of audio plays in milliseconds; in kManual mode sleepers block until
// a test calls advance() or set().
class SimulatedClock final : public Clock {
 public:
  enum class Mode { kFastForward, kManual };
  explicit SimulatedClock(Mode mode = Mode::kFastForward, int64_t start_ns = 1'000'000'000);
  int64_t now_ns() const override { return now_.load(std::memory_order_acquire); }
  void sleep_until(int64_t t_ns) override;
  void advance(int64_t dt_ns);
  void set(int64_t t_ns);  // never moves time backwards

 private:
  Mode mode_;
  std::atomic<int64_t> now_;
  std::mutex mu_;
  std::condition_variable cv_;
};

// CLOCK_MONOTONIC now, in ns, without going through a Clock object.
int64_t monotonic_now_ns();

constexpr int64_t kNsPerMs = 1'000'000;
constexpr int64_t kNsPerSec = 1'000'000'000;

}  // namespace mt
