// hal::Gpio: one GPIO chip's lines as the daemon uses them: input lines with debounced edge
// events (mute switch, wear sensor) and output lines (privacy LED).
//
// Shape (STYLE.md §2, "check once, at the front door"): the public methods are non-virtual. They
// validate every argument, apply active-low inversion and run the software debounce, then call
// the private do_*() methods, which a back end implements on RAW levels and RAW edges only. No
// back end repeats a check or sees a logical value. Back ends: hal::GpiodChip (libgpiod 1.6,
// mt/hal/gpiod_gpio.h) and sim::SimGpioChip (mt/sim/sim_gpio.h).
//
// Values. "Logical" is what the caller means (true = muted, worn, LED on); "raw" is the level on
// the pin. raw = logical XOR active_low, on inputs and outputs alike.
//
// Debounce. For an input line with debounce interval D, a change of the raw level is reported
// (as one GpioEvent, and in get()) only once the raw level has stayed unchanged for D since its
// last raw edge; a bounce whose pulses are all shorter than D produces nothing, and a bounce that
// settles at a new level produces exactly one event. Every raw edge restarts the interval, even
// one that reports the level already held (it means edges were missed, i.e. the line bounced).
// D = 0 reports every raw edge. Time comes from the Clock given to the constructor; raw edge
// timestamps are on that clock too. wait_event() never sleeps on the clock itself: it asks the
// back end to wait for raw edges until min(its timeout, the next debounce deadline), so how time
// passes during a wait on a SimulatedClock is the sim chip's business (mt/sim/sim_gpio.h).
//
// Events. wait_event() returns the debounced logical edges of all input lines in the order they
// became stable (for lines with equal D that is timestamp order). GpioEvent::timestamp_ns is the
// time of the raw edge that began the now-stable level, i.e. when the switch really moved, not
// when the debounce let it through (that is timestamp_ns + D). Raw edges are taken from the
// device inside wait_event() and get(); debounced events wait in a queue of kMaxQueuedEvents
// until wait_event() hands them out; beyond that the oldest are dropped with a warning.
//
// Threads. All methods are thread-safe, with two rules: wait_event() calls are serialised (a
// second caller waits for the first), and close() and the destructor must not run concurrently
// with any other call. The intended use is one event thread looping on wait_event() with a short
// timeout, while a policy thread calls get() and set() whenever it likes. A line requested while
// a wait is in progress is watched from the next wait.
//
// Real time. Nothing here is real-time safe: every method takes a mutex, and the libgpiod back
// end makes system calls. Never call a Gpio from the audio capture or inference threads.
//
// Errors (values, never exceptions): kInvalidArgument for an offset out of range (the message
// names the offset, the chip and its line count), a debounce or timeout out of range, an
// over-long label, using a line that is not requested, or set() on an input; kBusy for a line
// already requested (here or by another process); kNotFound from a back end's open for a chip
// that does not exist; kNotSupported where a back end lacks a feature (STYLE.md §3); kClosed
// after close(); anything else a back end reports, with the call that failed in the message.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "mt/core/clock.h"
#include "mt/core/error.h"

namespace mt::hal {

// A requested line. Its value is the line's offset on the chip; it stays valid until release()
// or close().
struct LineId {
  unsigned offset = 0;
  bool operator==(const LineId&) const = default;
};

struct InputConfig {
  unsigned offset = 0;
  bool active_low = false;          // true: a low pin reads as logical true
  int64_t debounce_ns = 0;          // 0 .. Gpio::kMaxDebounceNs
  std::string label = "meshtalkd";  // consumer name shown by gpioinfo; at most kMaxLabelLength
};

struct OutputConfig {
  unsigned offset = 0;
  bool active_low = false;     // true: logical true drives the pin low
  bool initial_value = false;  // logical value driven from the moment of the request
  std::string label = "meshtalkd";
};

// A debounced, logical edge on an input line.
struct GpioEvent {
  LineId line;
  bool value = false;        // the new logical value (true: became active)
  int64_t timestamp_ns = 0;  // Clock time of the raw edge that began this level (see above)
};

class Gpio {
 public:
  static constexpr int64_t kMaxDebounceNs = kNsPerSec;
  static constexpr std::size_t kMaxLabelLength = 31;  // the kernel keeps 31 characters
  static constexpr std::size_t kMaxQueuedEvents = 64;

  virtual ~Gpio() = default;
  Gpio(const Gpio&) = delete;
  Gpio& operator=(const Gpio&) = delete;

  // The chip's name ("gpiochip0", or the sim chip's name), for messages.
  std::string name() const;
  // Number of lines; valid offsets are 0 .. line_count() - 1.
  unsigned line_count() const;

  // Requests `config.offset` as an input watched for both edges. Its debounced value starts as
  // the level read at the request (no event is generated for it).
  Expected<LineId> request_input(const InputConfig& config);
  // Requests `config.offset` as an output driving `config.initial_value` at once.
  Expected<LineId> request_output(const OutputConfig& config);
  // Gives the line back to the chip; it may be requested again. Queued events stay queued.
  Status release(LineId line);

  // Logical value: for an input the debounced level at the current clock time, for an output
  // the last value set. For an input it first takes in the edges the device has delivered,
  // unless a wait_event() on another thread is doing that already (then it reports what that
  // thread has taken in, which lags the device by at most one wake-up).
  Expected<bool> get(LineId line);
  // Drives an output line to logical `value`. Every call reaches the device, even with the
  // value it already has.
  Status set(LineId line, bool value);

  // Blocks until the next debounced edge or for `timeout_ns` (0 polls, at most
  // kMaxWaitNs) measured on the Clock; returns the event, or std::nullopt when the time ran out.
  // With no input line requested it simply lets the timeout pass.
  static constexpr int64_t kMaxWaitNs = 3600 * kNsPerSec;
  Expected<std::optional<GpioEvent>> wait_event(int64_t timeout_ns);

  // Releases every line and the device; afterwards every call returns kClosed. Idempotent. The
  // destructor releases everything too, without close().
  void close();

 protected:
  // `clock` must outlive the Gpio. Back ends hand in the clock their raw timestamps use.
  explicit Gpio(Clock& clock) : clock_(clock) {}

  // A raw edge as a back end reports it: the line's new raw level and when it changed.
  struct RawEdge {
    unsigned offset = 0;
    bool level = false;
    int64_t timestamp_ns = 0;
  };

 private:
  // Back-end contract. The front door calls these only with arguments it has checked: an offset
  // below do_line_count(), a line it has not requested (for do_request_*) or has requested (for
  // the others), an output for do_write_raw, a label within kMaxLabelLength. Levels are raw.
  // All but do_wait_raw_edges() are called with the front door's mutex held, so they never run
  // concurrently with each other; do_wait_raw_edges() runs on one thread at a time, but
  // concurrently with the others, and must tolerate that. Only do_name() and do_line_count()
  // are called after do_close(), and must still answer.
  virtual std::string do_name() const = 0;
  virtual unsigned do_line_count() const = 0;
  // Requests the line for both-edge events; returns its raw level right after the request.
  virtual Expected<bool> do_request_input(unsigned offset, const std::string& label) = 0;
  virtual Status do_request_output(unsigned offset, const std::string& label, bool raw_initial) = 0;
  virtual void do_release(unsigned offset) = 0;
  virtual Status do_write_raw(unsigned offset, bool raw) = 0;
  // Appends the raw edges of requested input lines to `out`, waiting up to `timeout_ns` on the
  // clock for the first one (0: do not block). Returns Ok with nothing appended on timeout.
  virtual Status do_wait_raw_edges(int64_t timeout_ns, std::vector<RawEdge>& out) = 0;
  virtual void do_close() = 0;

  struct Line {
    bool output = false;
    bool active_low = false;
    int64_t debounce_ns = 0;
    std::string label;
    bool stable_raw = false;     // the debounced raw level (outputs: the level driven)
    bool last_raw = false;       // the raw level after the latest raw edge
    int64_t last_change_ns = 0;  // time of the latest raw edge
    bool pending() const { return !output && last_raw != stable_raw; }
  };

  Status check_open() const;
  Expected<Line*> find(LineId line, const char* what);
  Status check_new(unsigned offset, const std::string& label);
  std::string line_name(unsigned offset) const;
  // Moves raw edges into the debounce, in timestamp order.
  void feed(std::vector<RawEdge>& edges);
  // Reports every pending level that has been stable for its interval by time `t_ns`, in order.
  void mature_until(int64_t t_ns);
  int64_t next_maturity_ns() const;
  // Takes raw edges from the device without blocking, unless a wait_event() is already doing so.
  Status pump_if_idle(std::unique_lock<std::mutex>& lock);

  Clock& clock_;
  mutable std::mutex mu_;
  std::condition_variable pump_cv_;
  bool pumping_ = false;  // a thread is inside do_wait_raw_edges(); guarded by mu_
  bool closed_ = false;
  std::map<unsigned, Line> lines_;
  std::deque<GpioEvent> events_;
  std::vector<RawEdge> edge_buffer_;  // used only by the thread that holds pumping_
  uint64_t dropped_events_ = 0;
};

}  // namespace mt::hal
