// The capture thread. Contract: capture_loop.h.
#include "capture_loop.h"

#include <algorithm>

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

void CaptureLoop::run() {
  s_.status.capture_cpu.start();
  if (s_.options.on_thread_start) s_.options.on_thread_start("capture");
  block_.resize(static_cast<std::size_t>(hal::period_frames(s_.audio_config)));
  DaemonStatus& st = s_.status;

  while (!s_.stop_requested.load()) {
    const uint64_t seen = s_.capture_bell.seq();
    if (!s_.capture_enabled.load()) {
      pause(seen);
      continue;
    }
    if (!open_) {
      if (!open(seen)) continue;
    } else if (!st.capture_active.load()) {
      expect_overrun_ = true;  // resumed a stopped PCM: it has overrun while nobody read it
    }
    if (!st.capture_active.exchange(true)) s_.wake_control();

    auto r = source_.read(block_, kReadTimeoutNs);
    st.capture_heartbeat.fetch_add(1, std::memory_order_relaxed);
    if (!s_.capture_enabled.load()) continue;  // muted while reading: this block is not used
    if (!r.ok()) {
      on_read_error(r.error());
      s_.work.ring();  // the inference loop decides whether the face needs silence now
      continue;
    }
    expect_overrun_ = false;
    if (st.source_gone.exchange(false)) {
      ++run_;  // reopened inside read(): its positions are no longer the run's before
      MT_LOG(kInfo) << "microphone back: " << source_.description();
      s_.wake_control();
      s_.work.ring();
    }
    push(*r);
  }
  if (open_) source_.close();
  if (st.capture_active.exchange(false)) s_.wake_control();
  st.capture_cpu.finish();
}

void CaptureLoop::pause(uint64_t seen) {
  if (open_ && s_.close_when_disabled.load()) {
    source_.close();
    open_ = false;
    MT_LOG(kInfo) << "capture stopped: " << source_.description() << " closed";
  }
  s_.status.source_gone = false;
  if (s_.status.capture_active.exchange(false)) s_.wake_control();
  if (!s_.capture_enabled.load() && !s_.stop_requested.load()) s_.capture_bell.wait(seen, -1);
}

bool CaptureLoop::open(uint64_t seen) {
  s_.status.capture_heartbeat.fetch_add(1, std::memory_order_relaxed);  // retrying is progress
  Status s = source_.open(s_.audio_config);
  if (!s.ok()) {
    if (open_error_is_permanent(s.code())) {
      Error e = s.error();
      s_.fail(e.context("cannot open the microphone"));  // stops the loop
      return false;
    }
    if (failed_opens_++ == 0)
      MT_LOG(kError) << "cannot open the microphone: " << s.error().message();
    if (!s_.status.source_gone.exchange(true)) s_.wake_control();
    s_.capture_bell.wait(seen, kOpenRetryNs);
    return false;
  }
  failed_opens_ = 0;
  open_ = true;
  ++run_;
  MT_LOG(kInfo) << "capturing from " << source_.description();
  return true;
}

void CaptureLoop::on_read_error(const Error& e) {
  DaemonStatus& st = s_.status;
  switch (e.code()) {
    case Errc::kOverrun:
      if (expect_overrun_) {
        expect_overrun_ = false;
      } else {
        st.overruns.fetch_add(1);
        MT_LOG(kWarn) << e.message();
      }
      break;
    case Errc::kDeviceGone:
      if (!st.source_gone.exchange(true)) {
        st.device_losses.fetch_add(1);
        MT_LOG(kWarn) << e.message() << "; waiting for it to come back";
        s_.wake_control();
        s_.work.ring();
      }
      break;
    case Errc::kTimeout:
      break;  // a stalled device: the inference loop keeps the face alive
    case Errc::kEndOfStream:
      MT_LOG(kInfo) << e.message();
      st.source_ended = true;
      s_.work.ring();
      s_.wake_control();
      while (s_.capture_enabled.load() && !s_.stop_requested.load()) {
        const uint64_t seen = s_.capture_bell.seq();
        if (!s_.capture_enabled.load() || s_.stop_requested.load()) break;
        s_.capture_bell.wait(seen, -1);
      }
      break;
    default: {
      Error copy = e;
      s_.fail(copy.context("reading the microphone"));
      break;
    }
  }
}

void CaptureLoop::push(const hal::AudioBlock& b) {
  DaemonStatus& st = s_.status;
  if (!s_.led_lit.load()) {
    // Captured before the LED could follow the device's return: never used.
    st.unlit_samples.fetch_add(b.frames);
    return;
  }
  if (b.capture_ns < s_.enabled_at_ns.load()) return;  // left in a stopped PCM's buffer
  for (std::size_t off = 0; off < b.frames; off += kChunkFrames) {
    const std::size_t n = std::min(kChunkFrames, b.frames - off);
    AudioChunk* slot = s_.ring.producer_slot();
    if (slot == nullptr) {
      st.ring_overflow_samples.fetch_add(n);  // the inference loop is stuck: newest lost
      continue;
    }
    slot->capture_ns =
        b.capture_ns + static_cast<int64_t>(off) * kNsPerSec / s_.audio_config.sample_rate;
    slot->position = b.position + off;
    slot->run = run_;
    slot->frames = static_cast<uint32_t>(n);
    std::copy_n(block_.data() + off, n, slot->samples.data());
    // Counted in before the chunk becomes visible: the inference loop can pop it (and count it
    // out) the moment commit() returns, and fill_samples() must never see more out than in (an
    // unsigned underflow that would read as a full ring and drop it all).
    s_.ring_samples_in.fetch_add(n, std::memory_order_release);
    s_.ring.commit();
    if (s_.options.after_ring_commit) s_.options.after_ring_commit();
  }
  s_.work.ring();
}

}  // namespace mt::daemon
