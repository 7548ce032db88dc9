#include "mt/hal/audio_source.h"

namespace mt::hal {

const char* audio_state_name(AudioState state) {
  switch (state) {
    case AudioState::kClosed: return "closed";
    case AudioState::kRunning: return "running";
    case AudioState::kUnavailable: return "unavailable";
    case AudioState::kEnded: return "ended";
  }
  return "?";
}

int64_t period_frames(const AudioConfig& config) {
  return config.period_ns * config.sample_rate / kNsPerSec;
}

Status validate(const AudioConfig& c) {
  auto bad = [](const std::string& field, int64_t value, const std::string& range) {
    return Error(Errc::kInvalidArgument,
                 "audio config: " + field + " = " + std::to_string(value) + " (allowed " + range + ")");
  };
  if (c.sample_rate < 1000 || c.sample_rate > 384000) return bad("sample_rate", c.sample_rate, "1000..384000 Hz");
  if (c.channels < 1 || c.channels > 32) return bad("channels", c.channels, "1..32");
  if (c.period_ns < kNsPerMs || c.period_ns > kNsPerSec) return bad("period_ns", c.period_ns, "1 ms..1 s");
  if (c.periods < 2 || c.periods > 64) return bad("periods", c.periods, "2..64");
  if (period_frames(c) < 1) return bad("period_ns", c.period_ns, "at least one frame");
  return Status::Ok();
}

Status AudioSource::open(const AudioConfig& config) {
  MT_RETURN_IF_ERROR(validate(config));
  if (state() != AudioState::kClosed) close();
  lost_frames_.store(0, std::memory_order_relaxed);
  config_ = config;
  Status s = do_open(config);
  if (!s.ok()) {
    set_state(AudioState::kClosed);
    return s;
  }
  if (state() == AudioState::kClosed) set_state(AudioState::kRunning);
  return s;
}

Expected<AudioBlock> AudioSource::read(std::span<float> out, int64_t timeout_ns) {
  if (state() == AudioState::kClosed) {
    return Error(Errc::kClosed, "read from " + description() + ": the source is not open");
  }
  const auto channels = static_cast<std::size_t>(config_.channels);
  if (out.empty() || out.size() % channels != 0) {
    return Error(Errc::kInvalidArgument,
                 "read from " + description() + ": buffer of " + std::to_string(out.size()) +
                     " samples is not a whole, non-zero number of " + std::to_string(channels) +
                     "-channel frames");
  }
  if (state() == AudioState::kEnded) {
    return Error(Errc::kEndOfStream, description() + ": end of stream");
  }
  return do_read(out, timeout_ns < 0 ? 0 : timeout_ns);
}

void AudioSource::close() {
  if (state() == AudioState::kClosed) return;
  do_close();
  set_state(AudioState::kClosed);
}

}  // namespace mt::hal
