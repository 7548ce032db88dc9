// How far the daemon's inference thread has got, and a source wrapper that paces a simulated
// microphone by it.
//
// The inference thread reports into a ProgressBoard after every pass (DaemonOptions::progress;
// the daemon itself never waits on it). A LosslessSource wraps a simulated AudioSource: before
// each read, which moves a simulated clock on, it waits until the model has taken all the
// audio read so far and has bridged a gone or stalled microphone with silence up to the clock,
// and after a failed read (at the next read, once the daemon has handled the error) until the
// inference thread has seen that moment. With a kFastForward
// SimulatedClock the audio then plays as fast as the model runs, exactly as it would in real
// time, without drops (the daemon's tests run on it). Never around a real microphone: its
// clock does not wait.
#pragma once

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>

#include "mt/core/clock.h"
#include "mt/hal/audio_source.h"

namespace mt::daemon {

struct InferenceProgress {
  uint64_t passes = 0;       // reports so far
  int64_t timeline_ns = -1;  // capture time the model has heard audio or silence up to (-1: none)
  int64_t seen_ns = 0;       // the daemon's clock at the end of the last pass
  bool bridging = false;     // silence stands in for a gone or stalled microphone
  bool stopped = false;      // the daemon stops: nothing more is reported, nobody should wait
};

class ProgressBoard {
 public:
  // The daemon (Daemon::create) installs how much audio waits in its ring (read live) and how
  // to wake its inference thread; both thread-safe.
  void attach(std::function<uint64_t()> backlog, std::function<void()> wake_inference);
  // The daemon's destructor: both forgotten (they refer to it), the board stopped.
  void detach();
  void wake_inference() const;
  void report(const InferenceProgress& p);  // counts the passes itself
  void stop();
  InferenceProgress last() const;
  // Until done(last progress, backlog) holds, the daemon stops, or timeout_ns of real time
  // passed (< 0: no limit); true when done held.
  bool wait_until(const std::function<bool(const InferenceProgress&, uint64_t backlog)>& done,
                  int64_t timeout_ns);

 private:
  mutable std::mutex mu_;
  std::condition_variable cv_;
  InferenceProgress p_;
  std::function<uint64_t()> backlog_;
  std::function<void()> wake_;
};

class LosslessSource final : public hal::AudioSource {
 public:
  // clock: the daemon's (Devices::clock), which must outlive this source.
  LosslessSource(std::unique_ptr<hal::AudioSource> inner, std::shared_ptr<ProgressBoard> board,
                 const Clock& clock);

 private:
  Status do_open(const hal::AudioConfig& config) override;
  Expected<hal::AudioBlock> do_read(std::span<float> out, int64_t timeout_ns) override;
  void do_close() override;
  std::string do_describe() const override;

  void sync_inner();

  std::unique_ptr<hal::AudioSource> inner_;
  std::shared_ptr<ProgressBoard> board_;
  const Clock& clock_;
  uint64_t inner_lost_ = 0;
  int64_t settle_at_ns_ = -1;  // the clock when the last read failed (-1: it did not)
};

}  // namespace mt::daemon
