// The capture thread: the AudioSource's only caller (audio_source.h, "Threads"). It opens the
// source when the control thread enables capture, reads it, and pushes the audio into the
// ring; it never blocks on the inference thread (a LosslessSource around a simulated source
// may, inside read(): progress.h) and never touches the Gpio.
#include <pthread.h>

#include <algorithm>

#include "daemon_impl.h"
#include "mt/core/log.h"

namespace mt::daemon {
namespace {

constexpr int64_t kReadTimeoutNs = 100 * kNsPerMs;  // bounds every wait: stop and mute react fast
constexpr int64_t kOpenRetryNs = kNsPerSec;

// An AudioSource waits for an absent device itself (its open() succeeds, state kUnavailable),
// so these open() errors are a set-up that can never work (a rate the device cannot give, a
// file that is no audio, an ALSA name that is not defined): fatal, not retried for ever.
bool open_error_is_permanent(Errc code) {
  return code == Errc::kInvalidArgument || code == Errc::kBadFormat ||
         code == Errc::kNotSupported || code == Errc::kNotFound;
}

}  // namespace

void Daemon::Impl::capture_main() {
  clockid_t cid{};
  if (pthread_getcpuclockid(pthread_self(), &cid) == 0) {
    capture_cpu = cid;
    capture_cpu_set = true;
  }
  if (options.on_thread_start) options.on_thread_start("capture");
  hal::AudioSource& source = *devices.audio;
  const auto period = static_cast<std::size_t>(hal::period_frames(audio_config));
  std::vector<float> block(period);
  bool open = false;
  uint32_t run = 0;             // AudioChunk::run
  bool expect_overrun = false;  // after resuming a stopped (kStop) PCM its first overrun is ours
  uint64_t failed_opens = 0;

  while (!stop_requested.load()) {
    const uint64_t seen = capture_bell.seq();
    if (!capture_enabled.load()) {
      if (open && close_when_disabled.load()) {
        source.close();
        open = false;
        MT_LOG(kInfo) << "capture stopped: " << source.description() << " closed";
      }
      source_gone = false;
      if (capture_active.exchange(false)) wake_control();
      if (!capture_enabled.load() && !stop_requested.load()) capture_bell.wait(seen, -1);
      continue;
    }
    if (!open) {
      capture_heartbeat.fetch_add(1, std::memory_order_relaxed);  // retrying is progress too
      Status s = source.open(audio_config);
      if (!s.ok()) {
        if (open_error_is_permanent(s.code())) {
          Error e = s.error();
          fail(e.context("cannot open the microphone"));
          break;
        }
        if (failed_opens++ == 0)
          MT_LOG(kError) << "cannot open the microphone: " << s.error().message();
        if (!source_gone.exchange(true)) wake_control();
        capture_bell.wait(seen, kOpenRetryNs);
        continue;
      }
      failed_opens = 0;
      open = true;
      ++run;
      MT_LOG(kInfo) << "capturing from " << source.description();
    } else if (!capture_active.load()) {
      expect_overrun = true;  // resumed a stopped PCM: it has overrun while nobody read it
    }
    if (!capture_active.exchange(true)) wake_control();

    auto r = source.read(block, kReadTimeoutNs);
    capture_heartbeat.fetch_add(1, std::memory_order_relaxed);
    if (!capture_enabled.load()) continue;  // muted while reading: this block is not used
    if (!r.ok()) {
      switch (r.error().code()) {
        case Errc::kOverrun:
          if (expect_overrun) {
            expect_overrun = false;
          } else {
            overruns.fetch_add(1);
            MT_LOG(kWarn) << r.error().message();
          }
          break;
        case Errc::kDeviceGone:
          if (!source_gone.exchange(true)) {
            device_losses.fetch_add(1);
            MT_LOG(kWarn) << r.error().message() << "; waiting for it to come back";
            wake_control();
            work.ring();
          }
          break;
        case Errc::kTimeout:
          break;  // a stalled device: the inference thread keeps the face alive
        case Errc::kEndOfStream:
          MT_LOG(kInfo) << r.error().message();
          source_ended = true;
          work.ring();
          wake_control();
          while (capture_enabled.load() && !stop_requested.load()) {
            const uint64_t s = capture_bell.seq();
            if (!capture_enabled.load() || stop_requested.load()) break;
            capture_bell.wait(s, -1);
          }
          break;
        default:
          fail(r.error().context("reading the microphone"));
          break;
      }
      work.ring();  // the inference thread decides whether the face needs silence now
      continue;
    }
    expect_overrun = false;
    if (source_gone.exchange(false)) {
      ++run;  // reopened inside read(): its positions are no longer the run's before
      MT_LOG(kInfo) << "microphone back: " << source.description();
      wake_control();
      work.ring();
    }
    const hal::AudioBlock& b = *r;
    if (led_line && !led_lit.load()) {
      // Captured before the LED could follow the device's return: never used.
      unlit_samples.fetch_add(b.frames);
      continue;
    }
    if (b.capture_ns < enabled_at_ns.load()) continue;  // left in a stopped PCM's buffer
    for (std::size_t off = 0; off < b.frames; off += kChunkFrames) {
      const std::size_t n = std::min(kChunkFrames, b.frames - off);
      AudioChunk* slot = ring.producer_slot();
      if (slot == nullptr) {
        ring_overflow_samples.fetch_add(n);  // the inference thread is stuck: newest lost
        continue;
      }
      slot->capture_ns =
          b.capture_ns + static_cast<int64_t>(off) * kNsPerSec / audio_config.sample_rate;
      slot->position = b.position + off;
      slot->run = run;
      slot->frames = static_cast<uint32_t>(n);
      std::copy_n(block.data() + off, n, slot->samples.data());
      // Counted in before the chunk becomes visible: the inference thread can pop it (and
      // count it out) the moment commit() returns, and fill_samples() must never see more out
      // than in (an unsigned underflow that would read as a full ring and drop it all).
      ring_samples_in.fetch_add(n, std::memory_order_release);
      ring.commit();
      if (options.after_ring_commit) options.after_ring_commit();
    }
    work.ring();
  }
  if (open) source.close();
  if (capture_active.exchange(false)) wake_control();
}

}  // namespace mt::daemon
