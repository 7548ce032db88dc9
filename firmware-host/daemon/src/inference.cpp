// The inference thread: ring → Animator → shm::Writer. It owns the Animator, the Writer and the
// audio timeline (the capture time up to which the model has heard sound or silence), and it
// applies the real-time policy (daemon.h, "Real time"). It never touches the Gpio.
#include <pthread.h>
#include <time.h>

#include <algorithm>
#include <cmath>

#include "daemon_impl.h"
#include "meshtalk/shm_layout.h"
#include "mt/core/log.h"

namespace mt::daemon {
namespace {

using Kind = inference::SampleTag;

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

class Pipeline {
 public:
  explicit Pipeline(Daemon::Impl& d)
      : d_(d),
        rate_(d.audio_config.sample_rate),
        chunk_ns_(static_cast<int64_t>(kChunkFrames) * kNsPerSec / rate_),
        latency_(kLatencyWindow) {}

  void run();

 private:
  struct HistoryChunk {
    AudioChunk chunk;
    Kind kind = Kind::kReal;
  };

  void apply_pending();
  void enter_mode(InferenceMode m);
  bool check_drop();
  void process_real(const AudioChunk& c);
  bool fill_if_due(int64_t now);
  void push(std::span<const float> samples, int64_t capture_ns, Kind kind, bool record = true);
  void push_silence(int64_t from_ns, int64_t samples, Kind kind);
  void on_frame(const inference::AnimatedFrame& f);
  void publish(uint64_t frame_number, int64_t capture_ns, uint32_t flags,
               std::span<const float> positions, bool counts_latency);
  void publish_rest_frame();
  void end_utterance(bool flush, const char* why);
  void maybe_write_stats(int64_t now, bool force = false);
  void wait_for_work(uint64_t seen, int64_t fill_deadline_ns);
  int64_t fill_lag_ns() const;
  void report(int64_t now);

  Daemon::Impl& d_;
  const int rate_;
  const int64_t chunk_ns_;
  std::unique_ptr<inference::Animator> animator_;
  std::vector<float> template_;
  InferenceSettings settings_;
  InferenceMode mode_ = InferenceMode::kLive;
  inference::FrameCallback callback_;

  // The timeline: capture time (Devices::clock) of the end of the audio pushed so far; < 0
  // before the first audio of a new run.
  int64_t stream_ns_ = -1;
  Kind last_kind_ = Kind::kReal;
  // Set while the audio pushed last is captured audio of capture run run_ (AudioChunk) and
  // nothing came after it: a chunk of the same run then starts at next_position_ unless
  // samples were lost (or repeated) in between.
  bool positions_valid_ = false;
  uint32_t run_ = 0;
  uint64_t next_position_ = 0;
  // The utterance was restarted by a problem (a drop, a long gap, a model error): its first
  // frames, which have no history, are flagged degraded.
  bool cold_start_ = false;
  std::deque<HistoryChunk> history_;
  int64_t suppress_until_ns_ = INT64_MIN;  // replaying history: frames up to here are old

  uint64_t next_frame_ = 0;
  int64_t last_capture_ns_ = INT64_MIN;
  SlidingWindow latency_;
  int64_t next_stats_ns_ = 0;
  int64_t fps_mark_ns_ = 0;
  uint64_t fps_mark_frames_ = 0;
  uint64_t dropped_samples_ = 0;  // by this thread's policy; the ring's overflow is added
  int internal_errors_ = 0;
  std::vector<float> silence_;
};

void Pipeline::run() {
  animator_ = std::move(d_.initial_animator);
  settings_ = d_.initial_settings;
  {
    std::lock_guard lock(d_.state_mu);
    template_ = d_.assets.template_positions;
  }
  silence_.assign(kChunkFrames, 0.0f);
  callback_ = [this](const inference::AnimatedFrame& f) { on_frame(f); };
  next_stats_ns_ = d_.clock.now_ns() + settings_.stats_interval_ns;
  fps_mark_ns_ = d_.clock.now_ns();

  while (!d_.stop_requested.load()) {
    const uint64_t seen = d_.work.seq();
    d_.inference_heartbeat.fetch_add(1, std::memory_order_relaxed);
    if (d_.has_pending.load()) apply_pending();
    const InferenceMode m = d_.inference_mode.load();
    if (m != mode_) enter_mode(m);
    if (mode_ == InferenceMode::kIdle) {
      report(d_.clock.now_ns());
      maybe_write_stats(d_.clock.now_ns(), true);
      if (d_.inference_mode.load() == InferenceMode::kIdle && !d_.has_pending.load())
        d_.work.wait(seen, -1);  // near-zero CPU until the headset is worn again
      continue;
    }

    bool did = false;
    for (int i = 0; i < kMaxChunksPerPass && !d_.stop_requested.load(); ++i) {
      if (mode_ != InferenceMode::kIdle) (void)check_drop();  // before every chunk: see there
      AudioChunk* c = d_.ring.front();
      if (c == nullptr) break;
      process_real(*c);
      const uint32_t n = c->frames;
      d_.ring.pop();
      d_.ring_samples_out.fetch_add(n, std::memory_order_release);
      did = true;
    }
    if (d_.stop_requested.load()) break;

    if (d_.source_ended.load() && d_.ring.empty() && mode_ == InferenceMode::kLive) {
      end_utterance(true, nullptr);  // the last frames of a finite source
      maybe_write_stats(d_.clock.now_ns(), true);
      MT_LOG(kInfo) << "the audio source ended after " << next_frame_ << " frames; stopping";
      d_.stop_requested = true;
      d_.wake_all();
      break;
    }
    const int64_t now = d_.clock.now_ns();
    const bool filled = fill_if_due(now);
    did = did || filled;
    report(now);
    maybe_write_stats(now);
    if (did) continue;
    // When does the next silence chunk fall due?
    int64_t deadline = INT64_MAX;
    if (stream_ns_ >= 0 && d_.ring.empty()) deadline = stream_ns_ + chunk_ns_ + fill_lag_ns();
    wait_for_work(seen, deadline);
  }
  maybe_write_stats(d_.clock.now_ns(), true);
}

void Pipeline::report(int64_t now) {
  InferenceProgress p;
  p.timeline_ns = stream_ns_;
  p.seen_ns = now;
  p.bridging = d_.source_gone.load() || d_.inference_stalled.load();
  d_.options.progress->report(p);
}

void Pipeline::wait_for_work(uint64_t seen, int64_t deadline) {
  const int64_t now = d_.clock.now_ns();
  // Muted with the PCM closed or stopped, nothing else moves the clock on (a simulated one
  // stands still until someone sleeps on it): this thread paces the silence itself, sleeping
  // until the next chunk falls due, at most one chunk (10 ms) away, within which an unmute or
  // a stop is seen.
  if (mode_ == InferenceMode::kMuted && !d_.capture_active.load() && deadline != INT64_MAX) {
    if (d_.work.seq() == seen) d_.clock.sleep_until(deadline);
    return;
  }
  int64_t t = std::min<int64_t>(100 * kNsPerMs, next_stats_ns_ - now);
  if (deadline != INT64_MAX) t = std::min(t, deadline - now);
  d_.work.wait(seen, std::max<int64_t>(t, 0));
}

void Pipeline::apply_pending() {
  std::unique_ptr<PendingSwap> p;
  {
    std::lock_guard lock(d_.pending_mu);
    p = std::move(d_.pending);
    d_.has_pending = false;
  }
  if (!p) return;
  settings_ = p->settings;
  if (!p->animator) return;
  animator_ = std::move(p->animator);
  template_ = std::move(p->template_positions);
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

void Pipeline::enter_mode(InferenceMode m) {
  if (m == InferenceMode::kIdle) {
    // The headset is off: nothing captured before is worth animating any more.
    while (AudioChunk* c = d_.ring.front()) {
      const uint32_t n = c->frames;
      d_.ring.pop();
      d_.ring_samples_out.fetch_add(n, std::memory_order_release);
    }
    end_utterance(false, nullptr);
    stream_ns_ = -1;
    publish_rest_frame();
  } else if (mode_ == InferenceMode::kIdle) {
    stream_ns_ = -1;  // a new run: its timeline starts with its first audio
    positions_valid_ = false;
  }
  mode_ = m;
  d_.inference_stalled = false;
}

int64_t Pipeline::fill_lag_ns() const {
  const bool live_and_flowing = mode_ == InferenceMode::kLive && !d_.source_gone.load() &&
                                d_.capture_enabled.load() && !d_.inference_stalled.load();
  return live_and_flowing ? settings_.stall_ns : 0;
}

bool Pipeline::fill_if_due(int64_t now) {
  if (mode_ == InferenceMode::kIdle || !d_.ring.empty()) return false;
  const bool muted = mode_ == InferenceMode::kMuted;
  const bool gone = d_.source_gone.load();
  if (stream_ns_ < 0) {
    if (!muted && !gone) return false;  // live: the timeline starts with the first audio
    stream_ns_ = now;
  }
  const int64_t lag = fill_lag_ns();
  if (stream_ns_ + chunk_ns_ > now - lag) return false;
  const Kind kind = muted ? Kind::kMuted : Kind::kGap;
  if (kind == Kind::kGap && !d_.inference_stalled.exchange(true)) {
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

bool Pipeline::check_drop() {
  // Behind when the audio waiting would make its frames later than max_latency_ms: too much
  // of it in the ring, or the oldest of it already too old (a thread starved of CPU between
  // two chunks of a pass).
  const auto budget = static_cast<uint64_t>(settings_.budget_ns * rate_ / kNsPerSec);
  const int64_t now = d_.clock.now_ns();
  auto too_old = [&](const AudioChunk* c, int64_t limit_ns) {
    return c != nullptr && now - c->capture_ns > limit_ns;
  };
  const uint64_t fill = d_.fill_samples();
  if (fill <= budget && !too_old(d_.ring.front(), settings_.budget_ns)) return false;
  uint64_t dropped = 0;
  while (AudioChunk* c = d_.ring.front()) {
    if (d_.fill_samples() <= budget / 2 && !too_old(c, settings_.budget_ns / 2)) break;
    const uint32_t n = c->frames;
    d_.ring.pop();
    d_.ring_samples_out.fetch_add(n, std::memory_order_release);
    dropped += n;
  }
  dropped_samples_ += dropped;
  MT_LOG(kWarn) << "inference fell behind (" << fill * 1000 / static_cast<uint64_t>(rate_)
                << " ms of audio waiting): dropped the oldest "
                << dropped * 1000 / static_cast<uint64_t>(rate_) << " ms, restarting the utterance";
  end_utterance(false, "fell behind");
  stream_ns_ = -1;
  return true;
}

void Pipeline::end_utterance(bool flush, const char* why) {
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
  if (why != nullptr) d_.animator_resets.fetch_add(1);
}

void Pipeline::process_real(const AudioChunk& c) {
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
  if (d_.inference_stalled.exchange(false)) MT_LOG(kInfo) << "audio flows again";
  push(samples, t0, Kind::kReal);
  positions_valid_ = true;
  run_ = c.run;
  next_position_ = c.position + c.frames;
}

void Pipeline::push_silence(int64_t from_ns, int64_t n, Kind kind) {
  int64_t t = from_ns;
  for (int64_t done = 0; done < n;) {
    const int64_t k = std::min<int64_t>(n - done, static_cast<int64_t>(kChunkFrames));
    push(std::span<const float>(silence_.data(), static_cast<std::size_t>(k)), t, kind);
    done += k;
    t += k * kNsPerSec / rate_;
  }
}

void Pipeline::push(std::span<const float> samples, int64_t capture_ns, Kind kind, bool record) {
  // Once a stop is requested nothing more goes into the model: a slow or spinning model delays
  // the stop by the push in progress only (daemon.h, "Stopping"), not by a pass, a silence
  // fill or a reload's warm-up.
  if (samples.empty() || d_.stop_requested.load()) return;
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
  if (d_.options.before_model_push) d_.options.before_model_push();
  Status s = animator_->push(samples, capture_ns, kind, callback_);
  if (!s.ok()) {
    // kInternal resets the utterance inside the Animator; a model that keeps failing is fatal.
    MT_LOG(kError) << "model: " << s.error().message();
    if (++internal_errors_ >= 10) {
      Error e = s.error();
      d_.fail(e.context("the model failed 10 times"));
    }
    cold_start_ = true;
  }
}

void Pipeline::on_frame(const inference::AnimatedFrame& f) {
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

void Pipeline::publish(uint64_t frame_number, int64_t capture_ns, uint32_t flags,
                       std::span<const float> positions, bool counts_latency) {
  Status s = d_.writer->publish({frame_number, capture_ns, flags}, positions);
  if (!s.ok()) {
    Error e = s.error();
    d_.fail(e.context("publishing frame " + std::to_string(frame_number)));
    return;
  }
  const int64_t now = d_.clock.now_ns();
  last_capture_ns_ = std::max(last_capture_ns_, capture_ns);
  if (counts_latency && capture_ns > 0)
    latency_.push(static_cast<double>(now - capture_ns) / static_cast<double>(kNsPerMs));
  d_.frames_published.fetch_add(1, std::memory_order_relaxed);
  if (flags & MT_SHM_FLAG_SPEECH) d_.frames_speech.fetch_add(1, std::memory_order_relaxed);
  if (flags & MT_SHM_FLAG_SILENCE) d_.frames_silence.fetch_add(1, std::memory_order_relaxed);
  if (flags & MT_SHM_FLAG_MUTED) d_.frames_muted.fetch_add(1, std::memory_order_relaxed);
  if (flags & MT_SHM_FLAG_DEGRADED) d_.frames_degraded.fetch_add(1, std::memory_order_relaxed);
  if (d_.options.on_publish)
    d_.options.on_publish({frame_number, capture_ns, now, flags, positions});
}

void Pipeline::publish_rest_frame() {
  publish(next_frame_++, d_.clock.now_ns(), MT_SHM_FLAG_MUTED | MT_SHM_FLAG_SILENCE, template_,
          false);
}

void Pipeline::maybe_write_stats(int64_t now, bool force) {
  if (!force && now < next_stats_ns_) return;
  next_stats_ns_ = now + settings_.stats_interval_ns;
  const uint64_t dropped = dropped_samples_ + d_.ring_overflow_samples.load();
  d_.samples_dropped.store(dropped);
  const double p50 = latency_.quantile(0.5), p99 = latency_.quantile(0.99);
  d_.latency_p50_ms.store(p50);
  d_.latency_p99_ms.store(p99);
  const uint64_t frames = d_.frames_published.load();
  if (now > fps_mark_ns_) {
    d_.fps.store(static_cast<double>(frames - fps_mark_frames_) * 1e9 /
                 static_cast<double>(now - fps_mark_ns_));
  }
  fps_mark_ns_ = now;
  fps_mark_frames_ = frames;
  shm::WriterStats st;
  st.frames_dropped = d_.frames_spanned(dropped);
  st.audio_overruns = d_.overruns.load();
  st.latency_p50_us = static_cast<uint32_t>(std::lround(std::clamp(p50 * 1000, 0.0, 4e9)));
  st.latency_p99_us = static_cast<uint32_t>(std::lround(std::clamp(p99 * 1000, 0.0, 4e9)));
  d_.writer->set_stats(st);
}

}  // namespace

void Daemon::Impl::inference_main() {
  clockid_t cid{};
  if (pthread_getcpuclockid(pthread_self(), &cid) == 0) {
    inference_cpu = cid;
    inference_cpu_set = true;
  }
  if (options.on_thread_start) options.on_thread_start("inference");
  Pipeline(*this).run();
  timespec ts{};
  if (inference_cpu_set.load() && clock_gettime(cid, &ts) == 0)
    inference_cpu_final_ns = static_cast<int64_t>(ts.tv_sec) * kNsPerSec + ts.tv_nsec;
}

}  // namespace mt::daemon
