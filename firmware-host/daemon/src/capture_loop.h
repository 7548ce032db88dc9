// The capture loop: the AudioSource's only caller (audio_source.h, "Threads"). It opens the
// source when the controller enables capture (Shared::capture_enabled), reads it, splits each
// block into AudioChunks pushed into the ring, and reports what the source does in
// DaemonStatus. It never blocks on the inference loop (a LosslessSource around a simulated
// source may, inside read(): progress.h) and never touches the Gpio.
#pragma once

#include "shared.h"

namespace mt::daemon {

class CaptureLoop {
 public:
  CaptureLoop(Shared& shared, hal::AudioSource& source) : s_(shared), source_(source) {}
  void run();  // the capture thread, until a stop is requested

 private:
  void pause(uint64_t seen);           // capture disabled: close (or keep) the source, sleep
  bool open(uint64_t seen);            // false: not open (retried later, or a fatal error)
  void on_read_error(const Error& e);  // kOverrun, kDeviceGone, kTimeout, kEndOfStream, ...
  void push(const hal::AudioBlock& b);

  Shared& s_;
  hal::AudioSource& source_;
  std::vector<float> block_;
  bool open_ = false;
  uint32_t run_ = 0;             // AudioChunk::run
  bool expect_overrun_ = false;  // after resuming a stopped (kStop) PCM its first overrun is ours
  uint64_t failed_opens_ = 0;
};

}  // namespace mt::daemon
