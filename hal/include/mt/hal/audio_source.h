// AudioSource: where the daemon's samples come from (a microphone through ALSA, a WAV replay
// or a synthetic signal in sim/, a fault-injecting wrapper around any of them).
//
// Contract (every back end, checked by tests/audio's conformance suite):
//
// Threads. open(), read() and close() are called from one thread at a time, the capture
//   thread; they are not reentrant. state(), lost_frames(), config() and description() may be
//   called from any thread at any time (they read atomics or data fixed at open()).
//
// Format. The caller asks open() for a sample rate and a channel count; read() then delivers
//   exactly that: interleaved float32 in [-1, 1] at config().sample_rate with
//   config().channels channels, whatever the device runs at. A back end whose device runs at
//   another rate or channel count down-mixes (mean of channels) and resamples (libsoxr); it
//   never up-mixes: channels greater than the device's is kNotSupported.
//
// Blocking. read() blocks until at least one frame is available or `timeout_ns` (measured
//   on the source's Clock) has passed; it never blocks forever. It returns as many frames as
//   are ready, at most out.size() / channels. Back ends with a period deliver whole periods
//   where the caller's buffer allows.
//
// Timestamps. AudioBlock::capture_ns is the CLOCK_MONOTONIC time (or the injected Clock's
//   time in simulation) at which the block's first frame entered the device;
//   AudioBlock::position is that frame's index in the stream since open(), counting lost
//   frames, so a gap in positions is a gap in the sound.
//
// Errors. read() returns, as values, never as exceptions:
//   kOverrun      frames were lost because the caller read too late. The source has already
//                 recovered; lost_frames() grew by the number lost (the message says how
//                 many). The next read() continues with fresh audio. Reported once per event.
//   kDeviceGone   the device is gone ("microphone unavailable"); state() is kUnavailable and
//                 the source reopens it with exponential backoff inside later read() calls.
//                 When it returns, read() delivers audio again and state() is kRunning.
//   kTimeout      nothing arrived within timeout_ns.
//   kEndOfStream  a finite source (a WAV replay without looping) has delivered everything;
//                 state() is kEnded.
//   kClosed       read() on a source that is not open.
//   kInvalidArgument an empty buffer or one that is not a whole number of frames.
//   open() returns kNotFound (no such device or file), kBusy, kPermissionDenied,
//   kBadFormat (no usable sample format, rate or channel count) or kNotSupported, each with a
//   message that names the device or file and the value that failed.
//
// Ownership. The source owns its device handle; close() (also called by the destructor)
//   releases it. A closed source may be opened again.
#pragma once

#include <atomic>
#include <cstdint>
#include <span>
#include <string>

#include "mt/core/clock.h"
#include "mt/core/error.h"

namespace mt::hal {

enum class AudioState {
  kClosed,       // not open
  kRunning,      // capturing
  kUnavailable,  // device gone; reopening with backoff
  kEnded,        // a finite source delivered all of its samples
};
const char* audio_state_name(AudioState state);

struct AudioConfig {
  int sample_rate = 16000;         // delivered rate, Hz (1000 ... 384000)
  int channels = 1;                // delivered channels (1 ... 32)
  int64_t period_ns = 10'000'000;  // device period, i.e. the block size (1 ms ... 1 s)
  int periods = 4;                 // device buffer = periods × period (2 ... 64)
};

// Frames per period at the delivered rate.
int64_t period_frames(const AudioConfig& config);

struct AudioBlock {
  std::size_t frames = 0;  // frames written to the caller's buffer
  int64_t capture_ns = 0;  // capture time of the first frame
  uint64_t position = 0;   // stream index of the first frame (lost frames included)
};

class AudioSource {
 public:
  virtual ~AudioSource() = default;
  AudioSource(const AudioSource&) = delete;
  AudioSource& operator=(const AudioSource&) = delete;

  // Validates `config` and opens the device. Opening an open source closes it first.
  Status open(const AudioConfig& config);
  // See the contract above.
  Expected<AudioBlock> read(std::span<float> out, int64_t timeout_ns);
  void close();

  AudioState state() const { return state_.load(std::memory_order_acquire); }
  // Frames lost to overruns since open().
  uint64_t lost_frames() const { return lost_frames_.load(std::memory_order_relaxed); }
  // The configuration given to the last successful open().
  const AudioConfig& config() const { return config_; }
  // What this source is, for logs and errors: "alsa:hw:1,0 (48000 Hz S32 2 ch)".
  std::string description() const { return do_describe(); }

 protected:
  AudioSource() = default;
  void set_state(AudioState s) { state_.store(s, std::memory_order_release); }
  void add_lost_frames(uint64_t n) { lost_frames_.fetch_add(n, std::memory_order_relaxed); }

 private:
  virtual Status do_open(const AudioConfig& config) = 0;
  virtual Expected<AudioBlock> do_read(std::span<float> out, int64_t timeout_ns) = 0;
  virtual void do_close() = 0;
  virtual std::string do_describe() const = 0;

  AudioConfig config_;
  std::atomic<AudioState> state_{AudioState::kClosed};
  std::atomic<uint64_t> lost_frames_{0};
};

// Checks the ranges documented on AudioConfig; the error names the field and value.
Status validate(const AudioConfig& config);

}  // namespace mt::hal
