// meshtalkd's core (DESIGN.md "Data flow", docs/daemon.md): microphone → lock-free ring → the
// streaming MeshTalk Animator → the shared-memory segment, under the privacy GPIO policy.
// `meshtalkd` (main.cpp) is a thin command line around this class; the tests build a Daemon
// with simulated devices in their own process.
//
// Threads (all started by start(), joined by wait(); each one loop class in src/, meeting the
// others only in src/shared.h: docs/daemon.md):
//   capture    the only caller of the AudioSource: open/read/close. Splits each block into
//              AudioChunks pushed into an SpscRing; never waits for the inference thread (a
//              LosslessSource around a simulated source does, progress.h) and never calls the
//              Gpio.
//   inference  owns the Animator and the shm::Writer: pops chunks, pushes them into the model,
//              publishes every frame (frame numbers contiguous for the daemon's whole life,
//              across resets, reloads, mutes and faults) and writes the statistics into the
//              segment header about once per status interval. Never calls the Gpio.
//   control    the policy: GPIO events, the privacy LED, signals (a self-pipe), SIGHUP reloads,
//              systemd notifications (READY, STATUS, WATCHDOG, STOPPING), --json-status.
//   gpio       (only with a Gpio) loops on Gpio::wait_event() and hands events to control.
//
// Policy (docs/daemon.md "GPIO policy"):
//   mute switch on   capture stops (the PCM is closed, or with MuteMode::kStop left open and
//                    unread), the LED goes off once it has; the face idles: digital silence at
//                    real-time pace goes into the model, frames flagged MUTED | SILENCE.
//   wear sensor off  no capture, no inference: one last rest frame (the template, MUTED) is
//                    published, then every thread sleeps until the sensor says worn again;
//                    capture resumes (LED on) within a few ms of the debounced edge.
//   privacy LED      driven only by the control thread: lit before the PCM is opened, off only
//                    after it is closed (or stopped); off while the microphone is gone. Audio
//                    the capture thread reads while the LED is not lit (the source reopens an
//                    unplugged device by itself, before the LED can follow) is discarded, so
//                    no sound captured with the LED off ever reaches the model. Off on every
//                    exit path (stop(), signals, errors, the destructor).
// Real time: when the audio waiting in the ring would make frames later than
//   Config::max_latency_ms, the oldest is dropped (counted in frames_dropped), the Animator is
//   reset and the first frames after it are flagged DEGRADED. A microphone that is gone, or
//   stalled for Config::stall_ms, is replaced by silence (frames flagged DEGRADED) so that the
//   face never freezes; short gaps (overruns: a jump in the stream positions within one
//   capture run) are filled with exactly as much silence, long ones end the utterance.
// Frame flags: from the Animator's summary of each frame alone (animator.h, "Frame
//   summaries"; the daemon does no sample-to-frame arithmetic): MUTED when most of its samples
//   were muted silence; SPEECH when most were captured audio and their level is above
//   Config::speech_threshold_dbfs, else SILENCE; DEGRADED when some were a gap, its look-ahead
//   held a gap, it is one of the first frames of an utterance restarted by a problem (a drop, a
//   long gap, a model error), or the fallback model (Config::fallback) runs.
//
// Clock: Devices::clock times capture, pacing, statistics and latency (publish time − capture
//   time of the frame's audio). Use MonotonicClock on a device; in tests a SimulatedClock in
//   kFastForward mode, where the capture thread (or, while muted with the PCM closed, the
//   inference thread) moves time forward. The Gpio keeps its own clock (use MonotonicClock
//   with a SimGpioChip, IdleWait::kBlock).
//
// Stopping is bounded: wait() returns within kStopBoundNs (1.5 s) of the stop request (stop(),
//   SIGTERM / SIGINT, the end of a finite source, a fatal error), whatever state the daemon is
//   in. The inference thread checks the stop request before every push into the model, so a
//   slow or spinning model delays the stop by at most one push; the capture thread by at most
//   one read() (which the AudioSource contract bounds by its timeout). A thread that is still
//   running at the bound (a SIGHUP reload inside reload_config or a model load, a source whose
//   read() or open() does not return, one model call that does not return) is abandoned: it is
//   detached, and everything it may touch (the Impl: configuration, assets, source, ring,
//   counters, and the segment's writer while the inference thread is among them) is
//   deliberately leaked, never freed, so the abandoned thread can finish on valid memory. The
//   destructor then still turns the LED off and releases the GPIO (unless the gpio thread is
//   the one stuck) and unlinks the segment (unless the inference thread is). wait() logs which
//   thread it left behind. A process that exits right after (meshtalkd) loses nothing by it.
//   What the Impl does not own must outlive an abandoned thread too: Devices::clock (use
//   MonotonicClock), the DaemonOptions callbacks' captures.
//
// Errors are values: create() and start() return them; a fatal error inside a thread (the
//   writer refusing a frame, the model failing repeatedly, an audio source that cannot open
//   for a reason waiting will not cure: kInvalidArgument, kBadFormat, kNotSupported, kNotFound)
//   stops the daemon and wait() returns it. Nothing throws.
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <memory>
#include <span>
#include <string>

#include "mt/core/clock.h"
#include "mt/core/error.h"
#include "mt/daemon/assets.h"
#include "mt/daemon/config.h"
#include "mt/daemon/progress.h"
#include "mt/hal/audio_source.h"
#include "mt/hal/gpio.h"

namespace mt::daemon {

// The devices a Daemon runs on. The Daemon owns the source and the chip.
struct Devices {
  std::unique_ptr<hal::AudioSource> audio;  // required; closed (the daemon opens it)
  std::unique_ptr<hal::Gpio> gpio;          // null: no mute switch, wear sensor or LED
  Clock* clock = nullptr;  // see "Clock"; nullptr: MonotonicClock; outlives the Daemon
};

// The devices a Config names: hostcommon::make_audio_source(audio.source with loop, faults and
// alsa_config, on `clock`) and hostcommon::make_gpio_chip(gpio.chip, with enough lines for the
// configured offsets): "gpiod:CHIP", "none", or what the program registered ("sim": meshtalkd
// registers hostcommon::register_sim_gpio()). Errors name the source or the chip.
Expected<Devices> make_devices(const Config& config, Clock* clock = nullptr);

// --check-config: everything short of running: validate(), load_assets() (model loads,
// template matches its topology), make_devices() (sim files readable, the GPIO chip exists)
// and the GPIO offsets within the chip. Opens no PCM and creates no segment, so it may run
// beside a running daemon. Returns a one-line summary, or the first problem.
Expected<std::string> check_everything(const Config& config);

enum class DaemonState {
  kStarting,
  kCapturing,    // live: the microphone feeds the model
  kUnavailable,  // live, but the microphone is gone or stalled: silence keeps the face alive
  kMuted,        // the mute switch is on
  kIdle,         // the headset is not worn
  kStopping,
  kStopped,
};
const char* daemon_state_name(DaemonState state);

struct DaemonStats {
  DaemonState state = DaemonState::kStarting;
  uint64_t frames_published = 0;
  uint64_t frames_speech = 0, frames_silence = 0, frames_muted = 0, frames_degraded = 0;
  uint64_t frames_dropped = 0;   // frames' worth of audio dropped or lost (the header's field)
  uint64_t samples_dropped = 0;  // audio dropped by the real-time policy or the ring, samples
  uint64_t samples_discarded_unlit = 0;  // read while the LED was not lit, never used
  uint64_t audio_overruns = 0;           // the source's kOverrun events (the header's field)
  uint64_t device_losses = 0;            // times the microphone went away
  uint64_t animator_resets = 0;          // utterances ended by a drop or a long gap
  uint64_t reloads = 0, reloads_refused = 0;
  uint64_t output_sent = 0, output_dropped = 0;   // datagrams of the [output.*] senders
  double latency_ms_p50 = 0, latency_ms_p99 = 0;  // the last 300 frames of captured sound
  double fps = 0;                                 // over the last status interval (Devices::clock)
  bool led_on = false, muted = false, worn = true;
  int64_t inference_cpu_ns = 0, capture_cpu_ns = 0, control_cpu_ns = 0;  // thread CPU time
  uint64_t segment_generation = 0;
  std::string model;  // Assets::describe() of what is running
};

// A frame as published, for DaemonOptions::on_publish.
struct PublishedFrame {
  uint64_t frame_number = 0;
  int64_t capture_ns = 0;
  int64_t publish_ns = 0;  // Devices::clock
  uint32_t flags = 0;
  std::span<const float> positions;  // valid during the call only
  std::span<const float> weights;    // the segment's weights of the frame (ARKit's 52), or none
};

struct DaemonOptions {
  // SIGHUP reloads (reload_config()), SIGTERM / SIGINT stop, SIGUSR1 / SIGUSR2 go to
  // on_user_signal: create() installs handlers for them (restored to the default by the
  // destructor) that hand the signal to the control thread. One Daemon per process.
  bool handle_signals = false;
  // Where SIGHUP gets the new configuration (meshtalkd: resolve() of its command line).
  std::function<Expected<Config>()> reload_config;
  // SIGUSR1 / SIGUSR2 (with handle_signals), on the control thread (meshtalkd --gpio sim
  // toggles its simulated mute switch and wear sensor).
  std::function<void(int signo)> on_user_signal;
  // Where the inference thread reports its progress after every pass (progress.h): give the
  // same board to a LosslessSource around a simulated source. Null: a board of its own.
  std::shared_ptr<ProgressBoard> progress;
  // --json-status: one JSON object per line per status interval, and a last one at exit.
  std::ostream* json_status = nullptr;
  // Test hooks: called on the inference thread after every publish / at each thread's start
  // with its name ("capture", "inference", "control", "gpio").
  std::function<void(const PublishedFrame&)> on_publish;
  std::function<void(const char* thread)> on_thread_start;
  // Test hooks: on the capture thread after each chunk is in the ring (a test holds the thread
  // there so that the inference thread takes the chunk first); on the inference thread before
  // each push of audio into the model (a test makes the model slow or spin with it).
  std::function<void()> after_ring_commit;
  std::function<void()> before_model_push;
};

// How long wait() waits for the threads once a stop is requested (see "Stopping").
inline constexpr int64_t kStopBoundNs = 1500 * kNsPerMs;

class Daemon {
 public:
  // Creates the segment (kBusy, naming the other writer's pid, when a live daemon publishes
  // it already), requests the GPIO lines (the LED off), creates the Animator. Nothing runs yet.
  // kInvalidArgument when the config is invalid or the devices do not fit it.
  static Expected<std::unique_ptr<Daemon>> create(Config config, Assets assets, Devices devices,
                                                  DaemonOptions options = {});
  // stop(), wait(), LED off, lines released, segment unlinked; bounded like wait() (see
  // "Stopping": what an abandoned thread still needs is leaked, not freed).
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  // Starts the threads; returns once the control thread has applied the initial GPIO state
  // (READY=1 is sent then). Once only.
  Status start();
  // Blocks until the daemon has stopped: stop(), SIGTERM/SIGINT, the end of a finite source
  // (after its last frames), or a fatal error, which it returns. Ok otherwise. Returns at most
  // kStopBoundNs after the stop request, abandoning a thread that is stuck (see "Stopping").
  Status wait();
  // Asks the threads to stop; returns at once. Any thread, any time, repeatedly.
  void stop();
  // What SIGHUP does, with this configuration: applies the reloadable keys (docs/daemon.md;
  // the others are kept and logged as needing a restart), reloads a changed model (file or
  // options) and the template. A model or template that fails, or a face of another topology
  // than the segment's, is refused with the reason (the running one keeps going) and
  // reloads_refused grows. Blocks while it loads. Any thread; serialised.
  Status reload(const Config& config);

  DaemonStats stats() const;  // any thread
  const std::string& segment_name() const;

  struct Impl;  // src/daemon.cpp: the loops of src/shared.h around one Shared

 private:
  explicit Daemon(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace mt::daemon
