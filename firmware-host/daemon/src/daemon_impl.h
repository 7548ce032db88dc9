// The Daemon's insides, shared by daemon.cpp (life cycle, control and gpio threads),
// capture.cpp (capture thread) and inference.cpp (inference thread). Which thread owns which
// member is written beside it; "atomic" members are the only ones crossed between threads
// without a mutex.
#pragma once

#include <array>
#include <atomic>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "mt/core/posix.h"
#include "mt/core/stats.h"
#include "mt/daemon/daemon.h"
#include "mt/daemon/spsc_ring.h"
#include "mt/inference/animator.h"
#include "mt/shm/writer.h"

namespace mt::daemon {

// 10 ms of 16 kHz audio: what the ring carries. Blocks are split into chunks of at most this.
inline constexpr std::size_t kChunkFrames = 160;

struct AudioChunk {
  int64_t capture_ns = 0;  // of the first sample (Devices::clock)
  // The source's stream position of the first sample (hal::AudioBlock::position) in capture
  // run `run`: the capture thread starts a new run at every open and every return of a gone
  // device, within one run positions count every sample, lost ones included.
  uint64_t position = 0;
  uint32_t run = 0;
  uint32_t frames = 0;
  std::array<float, kChunkFrames> samples{};
};

// Wakes a thread that sleeps until "something changed". The waker bumps a sequence number;
// a sleeper remembers the number it saw before looking for work and sleeps only while it is
// unchanged, so that no ring is ever missed.
class Doorbell {
 public:
  void ring() {
    {
      std::lock_guard lock(mu_);
      ++seq_;
    }
    cv_.notify_all();
  }
  uint64_t seq() const {
    std::lock_guard lock(mu_);
    return seq_;
  }
  // Until the sequence differs from `seen`, or `timeout_ns` of real time (< 0: no limit).
  void wait(uint64_t seen, int64_t timeout_ns) {
    std::unique_lock lock(mu_);
    if (timeout_ns < 0) {
      cv_.wait(lock, [&] { return seq_ != seen; });
    } else {
      cv_.wait_for(lock, std::chrono::nanoseconds(timeout_ns), [&] { return seq_ != seen; });
    }
  }

 private:
  mutable std::mutex mu_;
  std::condition_variable cv_;
  uint64_t seq_ = 0;
};

// What the inference thread is asked to do.
enum class InferenceMode { kLive, kMuted, kIdle };

// Settings the inference thread reads; replaced as a whole by a reload.
struct InferenceSettings {
  int64_t budget_ns = 0;  // ring fill above which the oldest audio is dropped
  int64_t stall_ns = 0;
  double speech_rms = 0.01;
  int64_t stats_interval_ns = kNsPerSec;
  bool fell_back = false;  // running a fallback model: every frame DEGRADED
};

// A reload handed from the control thread to the inference thread.
struct PendingSwap {
  std::unique_ptr<inference::Animator> animator;  // null: keep the running one
  std::vector<float> template_positions;          // with a new animator: its template
  InferenceSettings settings;
};

struct Daemon::Impl {
  Impl(Config c, Assets a, Devices d, DaemonOptions o);

  // ---- fixed after create() -------------------------------------------------------------
  Config config;  // guarded by state_mu (reload replaces it)
  Assets assets;  // guarded by state_mu
  Devices devices;
  Clock& clock;
  DaemonOptions options;
  hal::AudioConfig audio_config;
  int model_fps = 30;                     // the model's (a reload may not change it, nor the rate)
  MuteMode mute_mode = MuteMode::kClose;  // not reloadable: read without a lock
  std::unique_ptr<shm::Writer> writer;    // the inference thread publishes; created in create()
  std::string segment_name;
  uint32_t segment_vertices = 0;  // the writer's, for reload() (which never touches the writer)
  std::optional<hal::LineId> mute_line, wear_line, led_line;
  int64_t model_delay_ns = 0;  // look-ahead + mel window: sound → frame, before any queueing

  // ---- ring: capture → inference ---------------------------------------------------------
  SpscRing<AudioChunk> ring;
  std::atomic<uint64_t> ring_samples_in{0};   // producer: samples committed
  std::atomic<uint64_t> ring_samples_out{0};  // consumer: samples popped
  Doorbell work;                              // wakes the inference thread
  Doorbell capture_bell;                      // wakes the capture thread
  UniqueFd control_fd;                        // eventfd: wakes the control thread
  void wake_control();
  void wake_all();

  // ---- control → capture -------------------------------------------------------------------
  std::atomic<bool> capture_enabled{false};
  std::atomic<bool> close_when_disabled{true};
  std::atomic<int64_t> enabled_at_ns{0};  // audio captured before this is stale (kStop resume)
  std::atomic<bool> led_lit{false};       // LED confirmed on (always true without an LED line)
  // ---- capture → everyone --------------------------------------------------------------------
  std::atomic<bool> capture_active{false};  // the source is open and being read
  std::atomic<bool> source_gone{false};
  std::atomic<bool> source_ended{false};
  std::atomic<uint64_t> capture_heartbeat{0};
  std::atomic<uint64_t> overruns{0};
  std::atomic<uint64_t> device_losses{0};
  std::atomic<uint64_t> ring_overflow_samples{0};
  std::atomic<uint64_t> unlit_samples{0};

  // ---- control → inference ---------------------------------------------------------------------
  std::atomic<InferenceMode> inference_mode{InferenceMode::kLive};
  std::mutex pending_mu;
  std::unique_ptr<PendingSwap> pending;  // guarded by pending_mu
  std::atomic<bool> has_pending{false};

  // ---- inference → everyone ---------------------------------------------------------------------
  std::atomic<uint64_t> inference_heartbeat{0};
  std::atomic<bool> inference_stalled{false};  // filling with silence for a gone/stalled source
  std::atomic<uint64_t> frames_published{0}, frames_speech{0}, frames_silence{0}, frames_muted{0},
      frames_degraded{0}, samples_dropped{0}, animator_resets{0};
  std::atomic<double> latency_p50_ms{0}, latency_p99_ms{0}, fps{0};

  // ---- control ----------------------------------------------------------------------------------
  std::atomic<bool> led_on{false};
  std::atomic<bool> muted{false}, worn{true};
  std::atomic<DaemonState> state{DaemonState::kStarting};
  std::atomic<uint64_t> reloads{0}, reloads_refused{0};
  std::mutex events_mu;
  std::deque<hal::GpioEvent> events;    // gpio thread → control, guarded by events_mu
  UniqueFd signal_fd, signal_write_fd;  // the self-pipe of handle_signals

  // ---- life cycle
  // ---------------------------------------------------------------------------------
  mutable std::mutex state_mu;  // config, assets
  std::mutex reload_mu;         // serialises reload()
  std::atomic<bool> stop_requested{false};
  std::mutex fatal_mu;
  std::optional<Error> fatal;  // guarded by fatal_mu
  void fail(Error e);          // records the first fatal error and stops
  std::mutex ready_mu;
  std::condition_variable ready_cv;
  bool ready = false;  // guarded by ready_mu: the control thread applied the initial state
  bool started = false, joined = false;
  std::thread capture_thread, inference_thread, control_thread, gpio_thread;
  // Which threads have finished, so that the stop path waits for them with a time limit
  // (daemon.h, "Stopping"). Each thread sets its flag as the last thing it does.
  std::mutex exit_mu;
  std::condition_variable exit_cv;  // a thread finished, or a stop was requested
  bool capture_done = false, inference_done = false, control_done = false, gpio_done = false,
       reload_done = true;  // guarded by exit_mu
  void thread_done(bool Impl::*flag);
  // Until `flag` is set or real time `deadline_ns` (monotonic) passes; whether it was set.
  bool wait_done(bool Impl::*flag, int64_t deadline_ns);
  // Joins `t` if `flag` is set by `deadline_ns`, else detaches it; whether it finished.
  bool join_by(std::thread& t, bool Impl::*flag, int64_t deadline_ns, const char* name);
  std::atomic<bool> abandoned{false};  // a thread was detached: the Impl must outlive it
  std::atomic<bool> inference_abandoned{false}, gpio_abandoned{false};
  std::atomic<clockid_t> capture_cpu{0}, inference_cpu{0}, control_cpu{0};
  std::atomic<bool> capture_cpu_set{false}, inference_cpu_set{false}, control_cpu_set{false};
  // The inference thread's CPU time when it ended (its clock cannot be read after that), so
  // that the statistics of a stopped daemon (the last --json-status line) still have it.
  std::atomic<int64_t> inference_cpu_final_ns{0};
  int64_t inference_cpu_now() const;  // the inference thread's CPU time so far
  // How many frames `samples` of audio at the model's rate span (for drop counts).
  uint64_t frames_spanned(uint64_t samples) const {
    return samples * static_cast<uint64_t>(model_fps) /
           static_cast<uint64_t>(audio_config.sample_rate);
  }

  // Threads.
  void capture_main();
  void inference_main();
  void control_main();
  void gpio_main();

  // Control helpers (control thread).
  void apply_policy();
  Status set_led(bool on);
  void start_capture();
  void stop_capture(bool close, int64_t ack_timeout_ns);
  void handle_signals();
  void take_gpio_events();
  // Daemon::stats(): every counter read once, for stats() and the status lines alike.
  DaemonStats snapshot() const;
  void send_status(bool final);
  bool healthy();
  uint64_t last_capture_beat = 0, last_inference_beat = 0;  // control thread
  Status reload(const Config& next);
  std::thread reload_thread;  // control thread: a SIGHUP reload in progress
  void reload_worker();
  std::mutex reload_state_mu;
  bool reload_running = false, reload_again = false;  // guarded by reload_state_mu

  // Shared helpers.
  InferenceSettings settings_from(const Config& c, bool fell_back) const;
  std::unique_ptr<inference::Animator> initial_animator;  // create() → inference thread
  InferenceSettings initial_settings;
  // Audio in the ring, samples. ring_samples_in counts a chunk before commit() publishes it
  // and ring_samples_out after pop(), so in >= out always (no underflow).
  uint64_t fill_samples() const {
    return ring_samples_in.load(std::memory_order_acquire) -
           ring_samples_out.load(std::memory_order_acquire);
  }
};

// Sub-second thread CPU time of another thread of this process.
int64_t thread_cpu_ns(clockid_t id);

}  // namespace mt::daemon
