// What the daemon's three loops share: the capture loop (capture_loop.h), the inference loop
// (inference_loop.h) and the controller (controller.h) meet only here: the ring between
// capture and inference, the doorbells, the requests the controller makes of the two loops
// (with what a reload hands the inference loop: PendingSwap, FrameWeights, FrameSenders),
// one status struct every loop writes its counters into (DaemonStatus, read once by
// Controller::snapshot()), the stop request and the fatal error, and the threads' exits. Which
// thread writes what is written beside it; the atomics are the only members crossed between
// threads without a mutex.
#pragma once

#include <time.h>

#include <array>
#include <atomic>
#include <condition_variable>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "mt/core/clock.h"
#include "mt/core/error.h"
#include "mt/core/posix.h"
#include "mt/daemon/daemon.h"
#include "mt/daemon/spsc_ring.h"
#include "mt/hal/audio_source.h"
#include "mt/inference/animator.h"
#include "mt/inference/arkit.h"
#include "mt/inference/blendshapes.h"
#include "mt/inference/visemes.h"
#include "mt/outputs/livelink.h"
#include "mt/outputs/osc.h"
#include "mt/shm/writer.h"

namespace mt::daemon {

// 10 ms of 16 kHz audio: what the ring carries. Blocks are split into chunks of at most this.
inline constexpr std::size_t kChunkFrames = 160;

struct AudioChunk {
  int64_t capture_ns = 0;  // of the first sample (Devices::clock)
  // The source's stream position of the first sample (hal::AudioBlock::position) in capture
  // run `run`: the capture loop starts a new run at every open and every return of a gone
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

// What the inference loop is asked to do.
enum class InferenceMode { kLive, kMuted, kIdle };

// Settings the inference loop reads; replaced as a whole by a reload.
struct InferenceSettings {
  int64_t budget_ns = 0;  // ring fill above which the oldest audio is dropped
  int64_t stall_ns = 0;
  double speech_rms = 0.01;
  int64_t stats_interval_ns = kNsPerSec;
  bool fell_back = false;  // running a fallback model: every frame DEGRADED
};

// The blendshape weights every published frame carries (docs/avatars.md): the solver on the
// running template, mapped to ARKit's 52 (mt/inference/arkit.h) in kArkitShapeNames' order,
// then the 15 visemes fitted to them (mt/inference/visemes.h) in kVisemeNames' order: the
// segment's weight names.
class FrameWeights {
 public:
  static Expected<std::unique_ptr<FrameWeights>> create(const inference::ExpressionBasis& basis,
                                                        std::span<const float> template_positions);
  static std::vector<std::string> names();  // ARKit's 52, then the visemes
  // The weights of `mesh` (its previous frame's when the mesh is not finite). Valid until the
  // next call.
  std::span<const float> of(std::span<const float> mesh);

 private:
  FrameWeights(inference::BlendshapeSolver s, inference::ArkitMapping m, inference::VisemeFit v)
      : solver_(std::move(s)), arkit_(m), visemes_(v) {}
  inference::BlendshapeSolver solver_;
  inference::ArkitMapping arkit_;
  inference::VisemeFit visemes_;
  std::vector<float> solved_, out_;
};

struct DaemonStatus;

// The senders of each frame's weights to the engines avatars run in (docs/avatars.md,
// "Senders"): made from the configuration by the controller (which resolves the addresses),
// used by the inference loop, where every datagram is one non-blocking send and a dropped one
// is counted (DaemonStatus::output_dropped), never waited for.
class FrameSenders {
 public:
  // `weight_names`: the segment's. kInvalidArgument naming the output when one is enabled but
  // cannot work (no weights to send, an address that does not resolve).
  static Expected<std::unique_ptr<FrameSenders>> create(
      const Config& c, const std::vector<std::string>& weight_names, int fps);
  // Every sender's datagrams of one frame, each counted sent or dropped.
  void send(uint64_t frame_number, std::span<const float> weights, DaemonStatus& status);
  // The senders, "; " between them ("Live Link Face to 127.0.0.1:11111 (subject meshtalk)");
  // "" for none.
  std::string describe() const;

 private:
  std::unique_ptr<outputs::LiveLinkSender> livelink_;
  std::string subject_;
  std::unique_ptr<outputs::OscSender> osc_;
  std::string osc_what_;  // "VMC (perfect-sync)", "VRChat (/avatar/parameters/v2/)"
};

// A reload handed from the controller to the inference loop.
struct PendingSwap {
  std::unique_ptr<inference::Animator> animator;  // null: keep the running one
  std::vector<float> template_positions;          // with a new animator: its template
  std::unique_ptr<FrameWeights> weights;          // with a new animator: null when none
  std::unique_ptr<FrameSenders> senders;          // always: the reloaded configuration's
  InferenceSettings settings;
};

// A thread's CPU clock, readable from the other threads (and its total once it has ended).
struct ThreadCpu {
  std::atomic<clockid_t> id{0};
  std::atomic<bool> known{false};
  std::atomic<int64_t> final_ns{0};  // set by the thread as it ends (its clock dies with it)
  void start();                      // on the thread itself
  void finish();                     // on the thread itself, last
  int64_t now_ns() const;            // so far; 0 when unknown
};

// The counters and flags the loops publish, each written by one thread only. Everything
// DaemonStats and the status lines report comes from here (Controller::snapshot()).
struct DaemonStatus {
  // capture loop
  std::atomic<bool> capture_active{false};  // the source is open and being read
  std::atomic<bool> source_gone{false};
  std::atomic<bool> source_ended{false};
  std::atomic<uint64_t> capture_heartbeat{0};
  std::atomic<uint64_t> overruns{0};
  std::atomic<uint64_t> device_losses{0};
  std::atomic<uint64_t> ring_overflow_samples{0};
  std::atomic<uint64_t> unlit_samples{0};
  // inference loop
  std::atomic<uint64_t> inference_heartbeat{0};
  std::atomic<bool> inference_stalled{false};  // filling with silence for a gone/stalled source
  std::atomic<uint64_t> frames_published{0}, frames_speech{0}, frames_silence{0}, frames_muted{0},
      frames_degraded{0}, samples_dropped{0}, animator_resets{0};
  std::atomic<double> latency_p50_ms{0}, latency_p99_ms{0}, fps{0};
  std::atomic<uint64_t> output_sent{0}, output_dropped{0};  // FrameSenders' datagrams
  // controller
  std::atomic<bool> led_on{false};
  std::atomic<bool> muted{false}, worn{true};
  std::atomic<DaemonState> state{DaemonState::kStarting};
  std::atomic<uint64_t> reloads{0}, reloads_refused{0};
  // each thread its own
  ThreadCpu capture_cpu, inference_cpu, control_cpu;
};

// The daemon's threads, for ThreadExits.
enum class DaemonThread { kCapture, kInference, kControl, kGpio, kReload };

// Which threads have finished, so that the stop path waits for them with a time limit
// (daemon.h, "Stopping"). Each thread marks itself done as the last thing it does.
class ThreadExits {
 public:
  void done(DaemonThread t);
  void reset(DaemonThread t);  // a new reload thread is about to start
  // Until `t` is done or real time `deadline_ns` (monotonic) passes; whether it was done.
  bool wait(DaemonThread t, int64_t deadline_ns);
  // Until `t` is done or `until()` holds (checked at every notify()).
  void wait_for(DaemonThread t, const std::function<bool()>& until);
  // Joins `thread` if `t` is done by `deadline_ns`, else detaches it and marks the daemon
  // abandoned (its memory is then kept for ever); whether it finished.
  bool join_by(std::thread& thread, DaemonThread t, int64_t deadline_ns, const char* name);
  void notify();  // wakes every wait: a stop was requested
  bool abandoned() const { return abandoned_.load(); }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  std::array<bool, 5> done_{false, false, false, false, true};  // guarded by mu_; no reload yet
  std::atomic<bool> abandoned_{false};
};

struct Shared {
  Shared(Clock& c, DaemonOptions o, hal::AudioConfig ac, int fps)
      : clock(c), options(std::move(o)), audio_config(ac), model_fps(fps), ring(256) {}

  // ---- fixed after Daemon::create() ------------------------------------------------------
  Clock& clock;
  DaemonOptions options;
  hal::AudioConfig audio_config;
  int model_fps;                        // the model's (a reload may not change it, nor the rate)
  std::unique_ptr<shm::Writer> writer;  // the inference loop publishes; ~Daemon releases it

  // ---- ring: capture → inference ---------------------------------------------------------
  SpscRing<AudioChunk> ring;
  std::atomic<uint64_t> ring_samples_in{0};   // producer: samples committed
  std::atomic<uint64_t> ring_samples_out{0};  // consumer: samples popped
  // Audio in the ring, samples. ring_samples_in counts a chunk before commit() publishes it
  // and ring_samples_out after pop(), so in >= out always (no underflow).
  uint64_t fill_samples() const {
    return ring_samples_in.load(std::memory_order_acquire) -
           ring_samples_out.load(std::memory_order_acquire);
  }
  void pop_chunk() {  // consumer
    const uint32_t n = ring.front()->frames;
    ring.pop();
    ring_samples_out.fetch_add(n, std::memory_order_release);
  }
  // How many frames `samples` of audio at the model's rate span (for drop counts).
  uint64_t frames_spanned(uint64_t samples) const {
    return samples * static_cast<uint64_t>(model_fps) /
           static_cast<uint64_t>(audio_config.sample_rate);
  }

  // ---- wake-ups ----------------------------------------------------------------------------
  Doorbell work;          // wakes the inference loop
  Doorbell capture_bell;  // wakes the capture loop
  UniqueFd control_fd;    // eventfd: wakes the controller (created in Daemon::create())
  void wake_control();
  void wake_all();

  // ---- controller → capture ----------------------------------------------------------------
  std::atomic<bool> capture_enabled{false};
  std::atomic<bool> close_when_disabled{true};
  std::atomic<int64_t> enabled_at_ns{0};  // audio captured before this is stale (kStop resume)
  std::atomic<bool> led_lit{true};        // LED confirmed on (always true without an LED line)

  // ---- controller → inference ---------------------------------------------------------------
  std::atomic<InferenceMode> inference_mode{InferenceMode::kLive};
  std::mutex pending_mu;
  std::unique_ptr<PendingSwap> pending;  // guarded by pending_mu
  std::atomic<bool> has_pending{false};

  DaemonStatus status;

  // ---- life cycle -------------------------------------------------------------------------
  std::atomic<bool> stop_requested{false};
  void fail(Error e);  // records the first fatal error and stops
  std::optional<Error> fatal_error() const;
  ThreadExits exits;

 private:
  mutable std::mutex fatal_mu_;
  std::optional<Error> fatal_;  // guarded by fatal_mu_
};

}  // namespace mt::daemon
