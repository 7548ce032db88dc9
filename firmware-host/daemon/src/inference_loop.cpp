// The inference thread. Contract: inference_loop.h.
#include "inference_loop.h"

#include <algorithm>
#include <cmath>

#include "meshtalk/shm_layout.h"
#include "mt/core/log.h"

namespace mt::daemon {
namespace {

// Short gaps in the captured audio (an overrun) are filled with silence; longer ones end the
// utterance. Within one capture run the stream positions give a gap exactly; across a bridge
// (silence stood in for a gone or stalled microphone, or muted time) only the capture times
// can, and within the tolerance a gap or an overlap there is timestamp jitter, left alone.
constexpr int64_t kMaxGapFillNs = 500 * kNsPerMs;
constexpr int64_t kGapToleranceNs = 15 * kNsPerMs;
constexpr int64_t kOverlapToleranceNs = 2 * kNsPerMs;
// Audio kept to warm up a new Animator after a reload, so that frames continue seamlessly.
constexpr std::size_t kHistoryChunks = 50;   // 0.5 s
constexpr std::size_t kLatencyWindow = 300;  // frames (10 s) of latency for p50 / p99
constexpr int kMaxChunksPerPass = 32;

}  // namespace

InferenceLoop::InferenceLoop(Shared& shared, std::unique_ptr<inference::Animator> animator,
                             std::vector<float> template_positions,
                             std::unique_ptr<FrameWeights> weights,
                             std::unique_ptr<FrameSenders> senders, InferenceSettings settings)
    : s_(shared),
      rate_(shared.audio_config.sample_rate),
      chunk_ns_(static_cast<int64_t>(kChunkFrames) * kNsPerSec / rate_),
      animator_(std::move(animator)),
      template_(std::move(template_positions)),
      weights_(std::move(weights)),
      senders_(std::move(senders)),
      no_weights_(shared.writer->weight_count(), 0.0f),
      settings_(settings),
      latency_(kLatencyWindow),
      silence_(kChunkFrames, 0.0f) {
  callback_ = [this](const inference::AnimatedFrame& f) { on_frame(f); };
}

void InferenceLoop::run() {
  s_.status.inference_cpu.start();
  if (s_.options.on_thread_start) s_.options.on_thread_start("inference");
  loop();
  s_.status.inference_cpu.finish();
}

void InferenceLoop::loop() {
  next_stats_ns_ = s_.clock.now_ns() + settings_.stats_interval_ns;
  fps_mark_ns_ = s_.clock.now_ns();

  while (!s_.stop_requested.load()) {
    const uint64_t seen = s_.work.seq();
    s_.status.inference_heartbeat.fetch_add(1, std::memory_order_relaxed);
    if (s_.has_pending.load()) apply_pending();
    const InferenceMode m = s_.inference_mode.load();
    if (m != mode_) enter_mode(m);
    if (mode_ == InferenceMode::kIdle) {
      report(s_.clock.now_ns());
      maybe_write_stats(s_.clock.now_ns(), true);
      if (s_.inference_mode.load() == InferenceMode::kIdle && !s_.has_pending.load())
        s_.work.wait(seen, -1);  // near-zero CPU until the headset is worn again
      continue;
    }

    bool did = false;
    for (int i = 0; i < kMaxChunksPerPass && !s_.stop_requested.load(); ++i) {
      if (mode_ != InferenceMode::kIdle) (void)check_drop();  // before every chunk: see there
      AudioChunk* c = s_.ring.front();
      if (c == nullptr) break;
      process_real(*c);
      s_.pop_chunk();
      did = true;
    }
    if (s_.stop_requested.load()) break;

    if (s_.status.source_ended.load() && s_.ring.empty() && mode_ == InferenceMode::kLive) {
      end_utterance(true, nullptr);  // the last frames of a finite source
      maybe_write_stats(s_.clock.now_ns(), true);
      MT_LOG(kInfo) << "the audio source ended after " << next_frame_ << " frames; stopping";
      s_.stop_requested = true;
      s_.wake_all();
      break;
    }
    const int64_t now = s_.clock.now_ns();
    const bool filled = fill_if_due(now);
    did = did || filled;
    report(now);
    maybe_write_stats(now);
    if (did) continue;
    // When does the next silence chunk fall due?
    int64_t deadline = INT64_MAX;
    if (stream_ns_ >= 0 && s_.ring.empty()) deadline = stream_ns_ + chunk_ns_ + fill_lag_ns();
    wait_for_work(seen, deadline);
  }
  maybe_write_stats(s_.clock.now_ns(), true);
}

void InferenceLoop::report(int64_t now) {
  InferenceProgress p;
  p.timeline_ns = stream_ns_;
  p.seen_ns = now;
  p.bridging = s_.status.source_gone.load() || s_.status.inference_stalled.load();
  s_.options.progress->report(p);
}

void InferenceLoop::wait_for_work(uint64_t seen, int64_t deadline) {
  const int64_t now = s_.clock.now_ns();
  // Muted with the PCM closed or stopped, nothing else moves the clock on (a simulated one
  // stands still until someone sleeps on it): this thread paces the silence itself, sleeping
  // until the next chunk falls due, at most one chunk (10 ms) away, within which an unmute or
  // a stop is seen.
  if (mode_ == InferenceMode::kMuted && !s_.status.capture_active.load() && deadline != INT64_MAX) {
    if (s_.work.seq() == seen) s_.clock.sleep_until(deadline);
    return;
  }
  int64_t t = std::min<int64_t>(100 * kNsPerMs, next_stats_ns_ - now);
  if (deadline != INT64_MAX) t = std::min(t, deadline - now);
  s_.work.wait(seen, std::max<int64_t>(t, 0));
}

void InferenceLoop::apply_pending() {
  std::unique_ptr<PendingSwap> p;
  {
    std::lock_guard lock(s_.pending_mu);
    p = std::move(s_.pending);
    s_.has_pending = false;
  }
  if (!p) return;
  settings_ = p->settings;
  senders_ = std::move(p->senders);
  if (!p->animator) return;
  animator_ = std::move(p->animator);
  template_ = std::move(p->template_positions);
  weights_ = std::move(p->weights);
  // Warm the new model up on the recent audio, publishing only what is newer than the last
  // frame out, so that the face continues without a hole.
  cold_start_ = false;
  suppress_until_ns_ = last_capture_ns_;
  const std::deque<HistoryChunk> replay = std::move(history_);
  history_.clear();
  for (const HistoryChunk& h : replay) {
    push(std::span<const float>(h.chunk.samples.data(), h.chunk.frames), h.chunk.capture_ns,
         h.kind);
  }
  MT_LOG(kInfo) << "reload: the new model took over at frame " << next_frame_ << " (warmed up on "
                << replay.size() * 10 << " ms of audio)";
}

void InferenceLoop::enter_mode(InferenceMode m) {
  if (m == InferenceMode::kIdle) {
    // The headset is off: nothing captured before is worth animating any more.
    while (s_.ring.front() != nullptr) s_.pop_chunk();
    end_utterance(false, nullptr);
    stream_ns_ = -1;
    publish_rest_frame();
  } else if (mode_ == InferenceMode::kIdle) {
    stream_ns_ = -1;  // a new run: its timeline starts with its first audio
    positions_valid_ = false;
  }
  mode_ = m;
  s_.status.inference_stalled = false;
}

int64_t InferenceLoop::fill_lag_ns() const {
  const bool live_and_flowing = mode_ == InferenceMode::kLive && !s_.status.source_gone.load() &&
                                s_.capture_enabled.load() && !s_.status.inference_stalled.load();
  return live_and_flowing ? settings_.stall_ns : 0;
}

bool InferenceLoop::fill_if_due(int64_t now) {
  if (mode_ == InferenceMode::kIdle || !s_.ring.empty()) return false;
  const bool muted = mode_ == InferenceMode::kMuted;
  const bool gone = s_.status.source_gone.load();
  if (stream_ns_ < 0) {
    if (!muted && !gone) return false;  // live: the timeline starts with the first audio
    stream_ns_ = now;
  }
  const int64_t lag = fill_lag_ns();
  if (stream_ns_ + chunk_ns_ > now - lag) return false;
  const Kind kind = muted ? Kind::kMuted : Kind::kGap;
  if (kind == Kind::kGap && !s_.status.inference_stalled.exchange(true)) {
    MT_LOG(kWarn) << (gone
                          ? std::string("microphone gone")
                          : "no audio for " + std::to_string(settings_.stall_ns / kNsPerMs) + " ms")
                  << ": the face goes on on silence (frames flagged degraded)";
    // The silence below is pushed as a gap: the frames whose look-ahead reaches into it, not
    // out yet, come out flagged too.
    if (!gone) {
      // A stall: its own time is lost (not dropped audio: there was none); silence from now.
      stream_ns_ = std::max(stream_ns_, now - chunk_ns_);
    }
  }
  // Fell far behind (a starved thread)? Skip the silence it can no longer use in time; the
  // silence after the jump stands for lost time, so it is a gap even when muted.
  Kind next = kind;
  const int64_t behind = now - stream_ns_;
  if (behind > settings_.budget_ns + chunk_ns_) {
    const int64_t skip = (behind - chunk_ns_) / chunk_ns_ * chunk_ns_;
    dropped_samples_ += static_cast<uint64_t>(skip * rate_ / kNsPerSec);
    stream_ns_ += skip;
    next = Kind::kGap;
  }
  int pushed = 0;
  while (stream_ns_ + chunk_ns_ <= now && pushed < kMaxChunksPerPass) {
    push(silence_, stream_ns_, next);
    next = kind;
    ++pushed;
  }
  return pushed > 0;
}

bool InferenceLoop::check_drop() {
  // Behind when the audio waiting would make its frames later than max_latency_ms: too much
  // of it in the ring, or the oldest of it already too old (a thread starved of CPU between
  // two chunks of a pass).
  const auto budget = static_cast<uint64_t>(settings_.budget_ns * rate_ / kNsPerSec);
  const int64_t now = s_.clock.now_ns();
  auto too_old = [&](const AudioChunk* c, int64_t limit_ns) {
    return c != nullptr && now - c->capture_ns > limit_ns;
  };
  const uint64_t fill = s_.fill_samples();
  if (fill <= budget && !too_old(s_.ring.front(), settings_.budget_ns)) return false;
  uint64_t dropped = 0;
  while (AudioChunk* c = s_.ring.front()) {
    if (s_.fill_samples() <= budget / 2 && !too_old(c, settings_.budget_ns / 2)) break;
    dropped += c->frames;
    s_.pop_chunk();
  }
  dropped_samples_ += dropped;
  MT_LOG(kWarn) << "inference fell behind (" << fill * 1000 / static_cast<uint64_t>(rate_)
                << " ms of audio waiting): dropped the oldest "
                << dropped * 1000 / static_cast<uint64_t>(rate_) << " ms, restarting the utterance";
  end_utterance(false, "fell behind");
  stream_ns_ = -1;
  return true;
}

void InferenceLoop::end_utterance(bool flush, const char* why) {
  if (flush) {
    Status s = animator_->finish(callback_);
    if (!s.ok()) MT_LOG(kError) << "finishing the utterance: " << s.error().message();
  } else {
    animator_->reset();
  }
  history_.clear();
  suppress_until_ns_ = INT64_MIN;
  positions_valid_ = false;
  cold_start_ = why != nullptr;
  if (why != nullptr) s_.status.animator_resets.fetch_add(1);
}

void InferenceLoop::process_real(const AudioChunk& c) {
  std::span<const float> samples(c.samples.data(), c.frames);
  int64_t t0 = c.capture_ns;
  if (positions_valid_ && c.run == run_) {
    // One continuous capture: the positions say how many samples were lost in between.
    if (c.position < next_position_) {  // repeated (never from a HAL source): drop them
      const auto skip =
          static_cast<std::size_t>(std::min<uint64_t>(next_position_ - c.position, samples.size()));
      dropped_samples_ += skip;
      samples = samples.subspan(skip);
      t0 += static_cast<int64_t>(skip) * kNsPerSec / rate_;
    } else if (const uint64_t lost = c.position - next_position_; lost > 0) {
      if (lost <= static_cast<uint64_t>(kMaxGapFillNs * rate_ / kNsPerSec)) {  // no overflow
        push_silence(stream_ns_, static_cast<int64_t>(lost), Kind::kGap);
      } else {
        end_utterance(true, "a long gap in the audio");
      }
    }
  } else if (stream_ns_ >= 0) {
    // After a bridge of silence, or in another run: the capture times.
    const int64_t dur = static_cast<int64_t>(c.frames) * kNsPerSec / rate_;
    if (t0 + dur <= stream_ns_ + kOverlapToleranceNs) {
      dropped_samples_ += c.frames;  // covered by silence already (a stall that ended)
      return;
    }
    if (t0 < stream_ns_ - kOverlapToleranceNs) {
      const auto skip = static_cast<std::size_t>((stream_ns_ - t0) * rate_ / kNsPerSec);
      dropped_samples_ += skip;
      samples = samples.subspan(std::min(skip, samples.size()));
      t0 += static_cast<int64_t>(skip) * kNsPerSec / rate_;
    }
    const int64_t gap = t0 - stream_ns_;
    if (gap > kGapToleranceNs) {
      if (gap <= kMaxGapFillNs) {
        push_silence(stream_ns_, gap * rate_ / kNsPerSec,
                     last_kind_ == Kind::kMuted ? Kind::kMuted : Kind::kGap);
      } else {
        end_utterance(true, "a long gap in the audio");
      }
    }
  }
  if (s_.status.inference_stalled.exchange(false)) MT_LOG(kInfo) << "audio flows again";
  push(samples, t0, Kind::kReal);
  positions_valid_ = true;
  run_ = c.run;
  next_position_ = c.position + c.frames;
}

void InferenceLoop::push_silence(int64_t from_ns, int64_t n, Kind kind) {
  int64_t t = from_ns;
  for (int64_t done = 0; done < n;) {
    const int64_t k = std::min<int64_t>(n - done, static_cast<int64_t>(kChunkFrames));
    push(std::span<const float>(silence_.data(), static_cast<std::size_t>(k)), t, kind);
    done += k;
    t += k * kNsPerSec / rate_;
  }
}

void InferenceLoop::push(std::span<const float> samples, int64_t capture_ns, Kind kind,
                         bool record) {
  // Once a stop is requested nothing more goes into the model: a slow or spinning model delays
  // the stop by the push in progress only (daemon.h, "Stopping"), not by a pass, a silence
  // fill or a reload's warm-up.
  if (samples.empty() || s_.stop_requested.load()) return;
  if (record) {
    HistoryChunk h;
    h.chunk.capture_ns = capture_ns;
    h.chunk.frames = static_cast<uint32_t>(std::min(samples.size(), kChunkFrames));
    std::copy_n(samples.data(), h.chunk.frames, h.chunk.samples.data());
    h.kind = kind;
    history_.push_back(h);
    if (history_.size() > kHistoryChunks) history_.pop_front();
  }
  stream_ns_ = capture_ns + static_cast<int64_t>(samples.size()) * kNsPerSec / rate_;
  last_kind_ = kind;
  if (kind != Kind::kReal) positions_valid_ = false;  // silence came after the captured audio
  if (s_.options.before_model_push) s_.options.before_model_push();
  Status s = animator_->push(samples, capture_ns, kind, callback_);
  if (!s.ok()) {
    // kInternal resets the utterance inside the Animator; a model that keeps failing is fatal.
    MT_LOG(kError) << "model: " << s.error().message();
    if (++internal_errors_ >= 10) {
      Error e = s.error();
      s_.fail(e.context("the model failed 10 times"));
    }
    cold_start_ = true;
  }
}

void InferenceLoop::on_frame(const inference::AnimatedFrame& f) {
  if (f.capture_ns <= suppress_until_ns_) return;  // already published by the previous model
  suppress_until_ns_ = INT64_MIN;
  // The flags from the frame's summary (animator.h, "Frame summaries"; daemon.h, "Frame flags").
  const uint32_t n = f.samples;
  const uint32_t real = n - f.muted_samples - f.gap_samples;
  const bool heard = n > 0 && real * 2 >= n;  // mostly captured audio
  uint32_t flags = 0;
  const bool is_muted = f.muted_samples * 2 > n;
  if (is_muted) flags |= MT_SHM_FLAG_MUTED;
  const bool speech = !is_muted && heard && f.rms > settings_.speech_rms;
  flags |= speech ? MT_SHM_FLAG_SPEECH : MT_SHM_FLAG_SILENCE;
  if (!f.at_start) cold_start_ = false;
  if (f.gap_samples > 0 || f.gap_ahead || (cold_start_ && f.at_start) || settings_.fell_back)
    flags |= MT_SHM_FLAG_DEGRADED;
  publish(next_frame_++, f.capture_ns, flags, f.positions, heard);
}

void InferenceLoop::publish(uint64_t frame_number, int64_t capture_ns, uint32_t flags,
                            std::span<const float> positions, bool counts_latency) {
  std::span<const float> weights;
  if (s_.writer->weight_count() > 0) weights = weights_ ? weights_->of(positions) : no_weights_;
  Status s = s_.writer->publish({frame_number, capture_ns, flags}, positions, weights);
  if (!s.ok()) {
    Error e = s.error();
    s_.fail(e.context("publishing frame " + std::to_string(frame_number)));
    return;
  }
  if (senders_ && !weights.empty()) senders_->send(frame_number, weights, s_.status);
  const int64_t now = s_.clock.now_ns();
  last_capture_ns_ = std::max(last_capture_ns_, capture_ns);
  if (counts_latency && capture_ns > 0)
    latency_.push(static_cast<double>(now - capture_ns) / static_cast<double>(kNsPerMs));
  s_.status.frames_published.fetch_add(1, std::memory_order_relaxed);
  if (flags & MT_SHM_FLAG_SPEECH) s_.status.frames_speech.fetch_add(1, std::memory_order_relaxed);
  if (flags & MT_SHM_FLAG_SILENCE) s_.status.frames_silence.fetch_add(1, std::memory_order_relaxed);
  if (flags & MT_SHM_FLAG_MUTED) s_.status.frames_muted.fetch_add(1, std::memory_order_relaxed);
  if (flags & MT_SHM_FLAG_DEGRADED)
    s_.status.frames_degraded.fetch_add(1, std::memory_order_relaxed);
  if (s_.options.on_publish)
    s_.options.on_publish({frame_number, capture_ns, now, flags, positions, weights});
}

void InferenceLoop::publish_rest_frame() {
  publish(next_frame_++, s_.clock.now_ns(), MT_SHM_FLAG_MUTED | MT_SHM_FLAG_SILENCE, template_,
          false);
}

void InferenceLoop::maybe_write_stats(int64_t now, bool force) {
  if (!force && now < next_stats_ns_) return;
  next_stats_ns_ = now + settings_.stats_interval_ns;
  const uint64_t dropped = dropped_samples_ + s_.status.ring_overflow_samples.load();
  s_.status.samples_dropped.store(dropped);
  const double p50 = latency_.quantile(0.5), p99 = latency_.quantile(0.99);
  s_.status.latency_p50_ms.store(p50);
  s_.status.latency_p99_ms.store(p99);
  const uint64_t frames = s_.status.frames_published.load();
  if (now > fps_mark_ns_) {
    s_.status.fps.store(static_cast<double>(frames - fps_mark_frames_) * 1e9 /
                        static_cast<double>(now - fps_mark_ns_));
  }
  fps_mark_ns_ = now;
  fps_mark_frames_ = frames;
  shm::WriterStats st;
  st.frames_dropped = s_.frames_spanned(dropped);
  st.audio_overruns = s_.status.overruns.load();
  st.latency_p50_us = static_cast<uint32_t>(std::lround(std::clamp(p50 * 1000, 0.0, 4e9)));
  st.latency_p99_us = static_cast<uint32_t>(std::lround(std::clamp(p99 * 1000, 0.0, 4e9)));
  s_.writer->set_stats(st);
}

}  // namespace mt::daemon
