#include "mt/sim/sim_audio_source.h"

#include <algorithm>
#include <cstring>

namespace mt::sim {

SimAudioSource::SimAudioSource(SimAudioOptions options, std::string name)
    : options_(options),
      clock_(options.clock ? options.clock : &MonotonicClock::instance()),
      name_(std::move(name)) {}

SimAudioSource::~SimAudioSource() { close(); }

Expected<std::unique_ptr<SimAudioSource>> SimAudioSource::from_file(const std::string& path,
                                                                    SimAudioOptions options) {
  auto clip = read_audio_file(path);
  if (!clip.ok()) return clip.error();
  return from_clip(std::move(clip.value()), path, options);
}

std::unique_ptr<SimAudioSource> SimAudioSource::from_clip(AudioClip clip, std::string name,
                                                          SimAudioOptions options) {
  std::unique_ptr<SimAudioSource> s(new SimAudioSource(options, std::move(name)));
  s->original_ = std::move(clip);
  return s;
}

std::unique_ptr<SimAudioSource> SimAudioSource::from_signal(std::unique_ptr<Signal> signal,
                                                            SimAudioOptions options) {
  std::unique_ptr<SimAudioSource> s(new SimAudioSource(options, signal->describe()));
  s->signal_ = std::move(signal);
  return s;
}

Expected<std::unique_ptr<SimAudioSource>> SimAudioSource::from_spec(const std::string& spec,
                                                                    SimAudioOptions options) {
  const std::string kinds[] = {"tone:", "sine:", "noise", "babble", "silence"};
  for (const auto& k : kinds) {
    if (spec.rfind(k, 0) == 0) {
      auto sig = parse_signal(spec);
      if (!sig.ok()) return sig.error();
      return from_signal(std::move(sig.value()), options);
    }
  }
  return from_file(spec, options);
}

std::string SimAudioSource::do_describe() const {
  std::string d = "sim:" + name_;
  if (!signal_ && original_.sample_rate > 0) {
    d += " (" + std::to_string(original_.sample_rate) + " Hz " + std::to_string(original_.channels) +
         " ch" + (options_.loop ? ", looping" : "") + ")";
  }
  return d;
}

Status SimAudioSource::do_open(const hal::AudioConfig& config) {
  if (signal_) MT_RETURN_IF_ERROR(signal_->check_rate(config.sample_rate));
  if (!signal_) {
    if (converted_.sample_rate != config.sample_rate || converted_.channels != config.channels) {
      auto c = convert_clip(original_, config.sample_rate, config.channels);
      if (!c.ok()) return c.error().context(do_describe());
      converted_ = std::move(c.value());
    }
    if (converted_.frames() == 0) {
      return Error(Errc::kBadFormat, do_describe() + ": no samples after conversion");
    }
  }
  start_ns_ = clock_->now_ns();
  position_ = 0;
  return Status::Ok();
}

void SimAudioSource::fill(float* out, std::size_t frames, uint64_t position) const {
  const auto ch = static_cast<std::size_t>(config().channels);
  if (signal_) {
    signal_->render(out, frames, config().sample_rate, config().channels, position);
    return;
  }
  const uint64_t total = converted_.frames();
  std::size_t done = 0;
  while (done < frames) {
    const uint64_t p = options_.loop ? (position + done) % total : position + done;
    const std::size_t n = static_cast<std::size_t>(std::min<uint64_t>(frames - done, total - p));
    std::memcpy(out + done * ch, converted_.samples.data() + p * ch, n * ch * sizeof(float));
    done += n;
  }
}

Expected<hal::AudioBlock> SimAudioSource::do_read(std::span<float> out, int64_t timeout_ns) {
  const hal::AudioConfig& cfg = config();
  const auto rate = static_cast<uint64_t>(cfg.sample_rate);
  const auto period = static_cast<uint64_t>(hal::period_frames(cfg));
  const uint64_t buffer = period * static_cast<uint64_t>(cfg.periods);
  const bool finite = !signal_ && !options_.loop;
  const uint64_t total = converted_.frames();
  const auto frame_time = [&](uint64_t frame) {
    return start_ns_ +
           static_cast<int64_t>(static_cast<unsigned __int128>(frame) * kNsPerSec / rate);
  };
  const int64_t deadline = clock_->now_ns() + timeout_ns;

  for (;;) {
    if (finite && position_ >= total) {
      set_state(hal::AudioState::kEnded);
      return Error(Errc::kEndOfStream, do_describe() + ": end of stream after " +
                                           std::to_string(total) + " frames");
    }
    const int64_t now = clock_->now_ns();
    // Frames of completed periods; a finite clip's last period may be partial.
    const auto elapsed = static_cast<unsigned __int128>(std::max<int64_t>(0, now - start_ns_));
    const auto frames_elapsed = static_cast<uint64_t>(elapsed * rate / kNsPerSec);
    uint64_t captured = frames_elapsed / period * period;
    if (finite && frames_elapsed >= total) captured = std::max(captured, total);
    if (finite) captured = std::min(captured, total);

    if (captured > position_ + buffer) {
      // The caller fell behind by more than the device buffer: like ALSA after an overrun,
      // everything captured so far is gone and capture restarts from now.
      const uint64_t lost = captured - position_;
      position_ = captured;
      add_lost_frames(lost);
      return Error(Errc::kOverrun, "overrun on " + do_describe() + ": lost " +
                                       std::to_string(lost) + " frames");
    }
    if (captured > position_) {
      const auto ch = static_cast<uint64_t>(cfg.channels);
      const uint64_t n = std::min<uint64_t>(captured - position_, out.size() / ch);
      fill(out.data(), static_cast<std::size_t>(n), position_);
      hal::AudioBlock block;
      block.frames = static_cast<std::size_t>(n);
      block.position = position_;
      block.capture_ns = frame_time(position_);
      position_ += n;
      return block;
    }
    uint64_t next_frame = (position_ / period + 1) * period;
    if (finite) next_frame = std::min(next_frame, total);
    const int64_t ready_at = frame_time(next_frame);
    if (ready_at > deadline) {
      clock_->sleep_until(deadline);
      return Error(Errc::kTimeout, "no audio from " + do_describe() + " within " +
                                       std::to_string(timeout_ns / kNsPerMs) + " ms");
    }
    clock_->sleep_until(ready_at);
  }
}

}  // namespace mt::sim
