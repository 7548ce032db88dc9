#include "mt/hal/alsa_source.h"

#include <alsa/asoundlib.h>

#include <algorithm>
#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <mutex>
#include <sys/stat.h>

#include "mt/core/log.h"
#include "mt/core/posix.h"

namespace mt::hal {
namespace {

// alsa-lib prints its own diagnostics to stderr; route them to our log instead, where they
// appear at debug level (our errors already say what failed).
void alsa_log_handler(const char* file, int line, const char* function, int err, const char* fmt,
                      ...) {
  char text[512];
  va_list ap;
  va_start(ap, fmt);
  std::vsnprintf(text, sizeof text, fmt, ap);
  va_end(ap);
  MT_LOG(kDebug) << "alsa-lib " << file << ":" << line << " " << function << ": " << text
                 << (err ? std::string(" (") + snd_strerror(err) + ")" : "");
}

void install_alsa_log_handler() {
  static std::once_flag once;
  std::call_once(once, [] { snd_lib_error_set_handler(alsa_log_handler); });
}

// The one wrapper for alsa-lib calls (STYLE.md §8): negative errno → Error naming the call.
Status alsa_call(int rc, const char* call, const std::string& args) {
  if (rc >= 0) return Status::Ok();
  return Error(errc_from_errno(rc), std::string(call) + "(" + args + ") failed: " +
                                        snd_strerror(rc) + " (errno " + std::to_string(-rc) + ")");
}

snd_pcm_format_t to_alsa(SampleFormat f) {
  switch (f) {
    case SampleFormat::kS16: return SND_PCM_FORMAT_S16_LE;
    case SampleFormat::kS32: return SND_PCM_FORMAT_S32_LE;
    case SampleFormat::kFloat32: return SND_PCM_FORMAT_FLOAT_LE;
  }
  return SND_PCM_FORMAT_UNKNOWN;
}

bool is_device_loss(long rc) {
  return rc == -ENODEV || rc == -EBADFD || rc == -ENOTTY || rc == -EIO || rc == -ENXIO ||
         rc == -ESHUTDOWN;
}

// Device frames in `ns` nanoseconds (in double: an unplug may last days at 192 kHz).
uint64_t frames_in_ns(int64_t ns, int rate) {
  return ns <= 0 ? 0 : static_cast<uint64_t>(static_cast<double>(ns) * rate / 1e9);
}

void sleep_until_ns(int64_t t) { MonotonicClock::instance().sleep_until(t); }

// Whether the configuration (`config_file`, or the system's when empty) defines the PCM
// `name`'s base ("hw" of "hw:1,0"): alsa-lib says ENOENT both for an undefined name, which
// will never appear, and for a defined one whose card is absent (an unplugged headset). Only
// the base is looked up, unexpanded, so that names whose arguments are resolved against the
// cards (sysdefault:CARD=X) count as defined while their card is away. True when unsure.
bool pcm_name_defined(const std::string& name, const std::string& config_file) {
  const std::string base = name.substr(0, name.find(':'));
  if (base.empty() || base.find_first_of(".{}") != std::string::npos) return true;
  snd_config_t* top = nullptr;
  bool own = false;  // snd_config_top (delete) or snd_config_update_ref (unref)
  if (!config_file.empty()) {
    if (snd_config_top(&top) < 0) return true;
    own = true;
    snd_input_t* in = nullptr;
    if (snd_input_stdio_open(&in, config_file.c_str(), "r") < 0) {
      snd_config_delete(top);
      return true;
    }
    const int rc = snd_config_load(top, in);
    snd_input_close(in);
    if (rc < 0) {
      snd_config_delete(top);
      return true;
    }
  } else if (snd_config_update_ref(&top) < 0) {
    return true;
  }
  snd_config_t* node = nullptr;
  const bool defined = snd_config_search(top, ("pcm." + base).c_str(), &node) == 0;
  if (own)
    snd_config_delete(top);
  else
    snd_config_unref(top);
  return defined;
}

}  // namespace

// RAII for the PCM handle and the configuration it was resolved in (STYLE.md §9). While the
// device is gone the object stays, without a handle, to remember how far the stream was read.
struct AlsaSource::Pcm {
  snd_pcm_t* pcm = nullptr;
  snd_config_t* config = nullptr;
  // CLOCK_MONOTONIC time up to which the device's frames have been read (the end of the last
  // block read, or the start of the stream): everything after it is lost if the stream stops.
  int64_t read_until_ns = 0;
  AlsaDeviceFormat format;  // as negotiated when it opened
  void release() {
    if (pcm) snd_pcm_close(pcm);
    if (config) snd_config_delete(config);
    pcm = nullptr;
    config = nullptr;
  }
  ~Pcm() { release(); }
};

AlsaSource::AlsaSource(AlsaOptions options) : options_(std::move(options)) {
  install_alsa_log_handler();
}

AlsaSource::~AlsaSource() { close(); }

std::string AlsaSource::do_describe() const {
  std::string d = "alsa:" + options_.pcm;
  if (pcm_ && pcm_->pcm) {
    d += " (" + std::to_string(device_.rate) + " Hz " + sample_format_name(device_.format) + " " +
         std::to_string(device_.channels) + " ch -> " + std::to_string(config().sample_rate) +
         " Hz " + std::to_string(config().channels) + " ch)";
  }
  return d;
}

Status AlsaSource::do_open(const AudioConfig&) {
  // A missing configuration file is a mistake in the set-up, not an absent microphone: never
  // wait for it.
  if (struct stat st {}; !options_.config_file.empty() && ::stat(options_.config_file.c_str(), &st) != 0) {
    return errno_error("stat", "ALSA configuration " + options_.config_file, errno);
  }
  reopen_attempts_ = 0;
  reopen_backoff_ns_ = options_.reopen_initial_ns;
  Status s = open_device();
  if (s.ok()) return s;
  const Errc c = s.code();
  if (c == Errc::kNotFound && !pcm_name_defined(options_.pcm, options_.config_file)) {
    // Not worth waiting for: no device of this name will ever appear.
    return Error(Errc::kNotFound,
                 "no such ALSA device '" + options_.pcm + "': the name is not defined in " +
                     (options_.config_file.empty()
                          ? std::string("the system's ALSA configuration")
                          : "the ALSA configuration " + options_.config_file) +
                     " (arecord -L lists the defined names)");
  }
  if (options_.wait_for_device &&
      (c == Errc::kNotFound || c == Errc::kDeviceGone || c == Errc::kBusy)) {
    MT_LOG(kWarn) << "microphone unavailable, will keep trying: " << s.error().message();
    set_state(AudioState::kUnavailable);
    next_reopen_ns_ = monotonic_now_ns() + reopen_backoff_ns_;
    return Status::Ok();
  }
  return s;
}

void AlsaSource::do_close() { close_device(); }

void AlsaSource::close_device() {
  pcm_.reset();
  converter_.reset();
}

Status AlsaSource::open_device() {
  const AudioConfig& cfg = config();
  const std::string& name = options_.pcm;
  auto pcm = std::make_unique<Pcm>();
  int rc = 0;
  if (!options_.config_file.empty()) {
    struct stat st {};
    if (::stat(options_.config_file.c_str(), &st) != 0) {
      return errno_error("stat", "ALSA configuration " + options_.config_file, errno);
    }
    MT_RETURN_IF_ERROR(alsa_call(snd_config_top(&pcm->config), "snd_config_top", ""));
    snd_input_t* in = nullptr;
    MT_RETURN_IF_ERROR(alsa_call(snd_input_stdio_open(&in, options_.config_file.c_str(), "r"),
                                 "snd_input_stdio_open", options_.config_file));
    rc = snd_config_load(pcm->config, in);
    snd_input_close(in);
    if (rc < 0) {
      return Error(Errc::kBadFormat, "ALSA configuration " + options_.config_file +
                                         " does not parse: " + snd_strerror(rc));
    }
    rc = snd_pcm_open_lconf(&pcm->pcm, name.c_str(), SND_PCM_STREAM_CAPTURE, SND_PCM_NONBLOCK,
                            pcm->config);
  } else {
    rc = snd_pcm_open(&pcm->pcm, name.c_str(), SND_PCM_STREAM_CAPTURE, SND_PCM_NONBLOCK);
  }
  if (rc < 0) {
    pcm->pcm = nullptr;
    return Error(errc_from_errno(rc), "cannot open capture PCM '" + name +
                                          "': " + snd_strerror(rc) +
                                          (options_.config_file.empty()
                                               ? std::string()
                                               : " (configuration " + options_.config_file + ")"));
  }
  snd_pcm_t* p = pcm->pcm;
  const std::string who = "PCM '" + name + "'";

  snd_pcm_hw_params_t* hw = nullptr;
  snd_pcm_hw_params_alloca(&hw);
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_hw_params_any(p, hw), "snd_pcm_hw_params_any", who));
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_hw_params_set_access(p, hw, SND_PCM_ACCESS_RW_INTERLEAVED),
                               "snd_pcm_hw_params_set_access", who + ", interleaved"));
  bool have_format = false;
  std::string tried;
  for (SampleFormat f : options_.formats) {
    tried += std::string(tried.empty() ? "" : ", ") + sample_format_name(f);
    if (snd_pcm_hw_params_test_format(p, hw, to_alsa(f)) == 0 &&
        snd_pcm_hw_params_set_format(p, hw, to_alsa(f)) == 0) {
      device_.format = f;
      have_format = true;
      break;
    }
  }
  if (!have_format) {
    return Error(Errc::kBadFormat, who + " accepts none of the sample formats " + tried);
  }
  unsigned channels = static_cast<unsigned>(options_.device_channels > 0 ? options_.device_channels
                                                                         : cfg.channels);
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_hw_params_set_channels_near(p, hw, &channels),
                               "snd_pcm_hw_params_set_channels_near",
                               who + ", " + std::to_string(channels)));
  unsigned rate = static_cast<unsigned>(options_.device_rate > 0 ? options_.device_rate
                                                                 : cfg.sample_rate);
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_hw_params_set_rate_near(p, hw, &rate, nullptr),
                               "snd_pcm_hw_params_set_rate_near",
                               who + ", " + std::to_string(rate) + " Hz"));
  unsigned period_us = static_cast<unsigned>(cfg.period_ns / 1000);
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_hw_params_set_period_time_near(p, hw, &period_us, nullptr),
                               "snd_pcm_hw_params_set_period_time_near",
                               who + ", " + std::to_string(period_us) + " us"));
  unsigned buffer_us = period_us * static_cast<unsigned>(cfg.periods);
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_hw_params_set_buffer_time_near(p, hw, &buffer_us, nullptr),
                               "snd_pcm_hw_params_set_buffer_time_near",
                               who + ", " + std::to_string(buffer_us) + " us"));
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_hw_params(p, hw), "snd_pcm_hw_params", who));

  snd_pcm_uframes_t period = 0, buffer = 0;
  snd_pcm_hw_params_get_period_size(hw, &period, nullptr);
  snd_pcm_hw_params_get_buffer_size(hw, &buffer);
  device_.rate = static_cast<int>(rate);
  device_.channels = static_cast<int>(channels);
  device_.period_frames = period;
  device_.buffer_frames = buffer;
  if (channels < static_cast<unsigned>(cfg.channels)) {
    return Error(Errc::kNotSupported, who + " offers " + std::to_string(channels) +
                                          " channels; " + std::to_string(cfg.channels) +
                                          " were asked for (no up-mixing)");
  }

  snd_pcm_sw_params_t* sw = nullptr;
  snd_pcm_sw_params_alloca(&sw);
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_sw_params_current(p, sw), "snd_pcm_sw_params_current", who));
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_sw_params_set_avail_min(p, sw, period),
                               "snd_pcm_sw_params_set_avail_min", who));
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_sw_params_set_tstamp_mode(p, sw, SND_PCM_TSTAMP_ENABLE),
                               "snd_pcm_sw_params_set_tstamp_mode", who));
  MT_RETURN_IF_ERROR(
      alsa_call(snd_pcm_sw_params_set_tstamp_type(p, sw, SND_PCM_TSTAMP_TYPE_MONOTONIC),
                "snd_pcm_sw_params_set_tstamp_type", who));
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_sw_params(p, sw), "snd_pcm_sw_params", who));

  // Reopened after a loss, with the same device format: keep the converter, so that positions
  // go on from where they were (jumping over the time the device was away) instead of
  // starting again from 0. A device that came back in another format gets a new converter,
  // whose positions start from 0 again.
  const bool reopened = pcm_ && converter_ && pcm_->format.rate == device_.rate &&
                        pcm_->format.channels == device_.channels;
  std::unique_ptr<CaptureConverter> fresh;
  if (!reopened) {
    auto conv = CaptureConverter::create(device_.rate, device_.channels, cfg.sample_rate,
                                         cfg.channels);
    if (!conv.ok()) return conv.error().context(who);
    fresh = std::move(conv.value());
  }
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_prepare(p), "snd_pcm_prepare", who));
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_start(p), "snd_pcm_start", who));
  pcm->read_until_ns = monotonic_now_ns();
  pcm->format = device_;

  raw_.resize(buffer * channels * sample_format_bytes(device_.format));
  floats_.resize(buffer * channels);
  if (reopened) {
    converter_->discontinuity(frames_in_ns(pcm->read_until_ns - pcm_->read_until_ns, device_.rate));
  } else {
    converter_ = std::move(fresh);
  }
  pcm_ = std::move(pcm);
  MT_LOG(kInfo) << "capturing from " << do_describe() << ", period " << period << " frames, buffer "
                << buffer << " frames";
  return Status::Ok();
}

Expected<AudioBlock> AlsaSource::device_gone(const std::string& why) {
  if (pcm_ && pcm_->pcm) {
    MT_LOG(kWarn) << "microphone unavailable: alsa:" << options_.pcm << ": " << why
                  << "; reopening with backoff";
    // Only the handle goes: pcm_ (how far the stream was read) and the converter (positions)
    // stay for the reopen.
    pcm_->release();
    reopen_backoff_ns_ = options_.reopen_initial_ns;
    next_reopen_ns_ = monotonic_now_ns() + reopen_backoff_ns_;
  }
  set_state(AudioState::kUnavailable);
  return Error(Errc::kDeviceGone, "microphone unavailable: alsa:" + options_.pcm + ": " + why);
}

Status AlsaSource::recover_overrun(uint64_t* lost_out) {
  snd_pcm_t* p = pcm_->pcm;
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_prepare(p), "snd_pcm_prepare", options_.pcm));
  MT_RETURN_IF_ERROR(alsa_call(snd_pcm_start(p), "snd_pcm_start", options_.pcm));
  // Lost: everything that entered the device after the last frame read, up to the restart
  // (the unread buffer included). This used to be buffer_frames + (status time stamp − trigger
  // time stamp), which holds for kernel PCMs, whose trigger time stamp is the xrun; alsa-lib's
  // ioplug PCMs (pulse, pipewire, bluealsa, jack ...) keep the *start* time there, so every
  // overrun counted the whole time since the stream started as lost.
  const int64_t restart_ns = monotonic_now_ns();
  const uint64_t lost_device = frames_in_ns(restart_ns - pcm_->read_until_ns, device_.rate);
  pcm_->read_until_ns = restart_ns;
  *lost_out = converter_->discontinuity(lost_device);
  return Status::Ok();
}

Status AlsaSource::resume_after_suspend() {
  snd_pcm_t* p = pcm_->pcm;
  int rc = -EAGAIN;
  for (int i = 0; i < options_.resume_retries && rc == -EAGAIN; ++i) {
    rc = snd_pcm_resume(p);
    // alsa-lib's ioplug PCMs drop the plugin's answer and return 0 even when the PCM is still
    // SUSPENDED: that is "not yet" too (otherwise read() spins through resume and wait).
    if (rc == 0 && snd_pcm_state(p) == SND_PCM_STATE_SUSPENDED) rc = -EAGAIN;
    if (rc == -EAGAIN) sleep_until_ns(monotonic_now_ns() + 10 * kNsPerMs);
  }
  if (rc < 0) {
    MT_RETURN_IF_ERROR(alsa_call(snd_pcm_prepare(p), "snd_pcm_prepare", options_.pcm));
    MT_RETURN_IF_ERROR(alsa_call(snd_pcm_start(p), "snd_pcm_start", options_.pcm));
    pcm_->read_until_ns = monotonic_now_ns();
  }
  converter_->discontinuity(0);
  return Status::Ok();
}

// Reads whatever the device holds (at most one buffer) into the converter. Returns 0 or the
// negative errno of the alsa-lib call that failed, for do_read() to recover from.
long AlsaSource::capture_available() {
  snd_pcm_t* p = pcm_->pcm;
  const snd_pcm_sframes_t avail = snd_pcm_avail_update(p);
  if (avail < 0) return avail;
  const auto frames = std::min<snd_pcm_uframes_t>(static_cast<snd_pcm_uframes_t>(avail),
                                                  device_.buffer_frames);
  if (frames == 0) return 0;
  const snd_pcm_sframes_t n = snd_pcm_readi(p, raw_.data(), frames);
  const int64_t now = monotonic_now_ns();
  if (n == -EAGAIN) return 0;
  if (n < 0) return n;
  // The block's first frame entered the device (n + what is still queued) frames ago.
  snd_pcm_sframes_t queued = snd_pcm_avail_update(p);
  if (queued < 0) queued = 0;
  const int64_t capture_ns = now - static_cast<int64_t>(n + queued) * kNsPerSec / device_.rate;
  pcm_->read_until_ns = now - static_cast<int64_t>(queued) * kNsPerSec / device_.rate;
  const auto samples = static_cast<std::size_t>(n) * static_cast<std::size_t>(device_.channels);
  to_float(device_.format, raw_.data(), samples, floats_.data());
  Status s = converter_->push(floats_.data(), static_cast<std::size_t>(n), capture_ns);
  if (!s.ok()) {
    MT_LOG(kError) << "alsa:" << options_.pcm << ": " << s.error().message();
    return -EIO;
  }
  return 0;
}

Expected<AudioBlock> AlsaSource::do_read(std::span<float> out, int64_t timeout_ns) {
  const int64_t deadline = monotonic_now_ns() + timeout_ns;
  for (;;) {
    int64_t now = monotonic_now_ns();
    if (!pcm_ || !pcm_->pcm) {
      // Gone: reopen with exponential backoff, never waiting past the deadline.
      if (now >= next_reopen_ns_) {
        ++reopen_attempts_;
        Status s = open_device();
        if (s.ok()) {
          MT_LOG(kInfo) << "microphone back: " << do_describe();
          set_state(AudioState::kRunning);
          reopen_backoff_ns_ = options_.reopen_initial_ns;
          continue;
        }
        reopen_backoff_ns_ = std::min(reopen_backoff_ns_ * 2, options_.reopen_max_ns);
        next_reopen_ns_ = now + reopen_backoff_ns_;
        MT_LOG(kDebug) << "reopen " << options_.pcm << " failed (" << s.error().message()
                       << "), next try in " << reopen_backoff_ns_ / kNsPerMs << " ms";
      }
      if (next_reopen_ns_ >= deadline) {
        sleep_until_ns(deadline);
        return Error(Errc::kDeviceGone, "microphone unavailable: alsa:" + options_.pcm +
                                            " (next reopen in " +
                                            std::to_string((next_reopen_ns_ - deadline) / kNsPerMs) +
                                            " ms)");
      }
      sleep_until_ns(next_reopen_ns_);
      continue;
    }

    AudioBlock block;
    block.frames = converter_->pull(out, &block.capture_ns, &block.position);
    if (block.frames > 0) return block;

    if (now >= deadline) {
      return Error(Errc::kTimeout, "no audio from alsa:" + options_.pcm + " within " +
                                       std::to_string(timeout_ns / kNsPerMs) + " ms");
    }
    const int wait_ms = static_cast<int>(std::max<int64_t>(1, (deadline - now + kNsPerMs - 1) / kNsPerMs));
    long rc = snd_pcm_wait(pcm_->pcm, wait_ms);
    if (rc >= 0) rc = capture_available();
    if (rc == -EPIPE) {
      uint64_t lost = 0;
      Status s = recover_overrun(&lost);
      if (!s.ok()) return device_gone(s.error().message());
      add_lost_frames(lost);
      return Error(Errc::kOverrun, "overrun on alsa:" + options_.pcm + ": lost " +
                                       std::to_string(lost) + " frames");
    }
    if (rc == -ESTRPIPE) {
      Status s = resume_after_suspend();
      if (!s.ok()) return device_gone(s.error().message());
      continue;
    }
    if (rc < 0 && is_device_loss(rc)) return device_gone(snd_strerror(static_cast<int>(rc)));
    if (rc < 0) return alsa_call(static_cast<int>(rc), "snd_pcm_wait", options_.pcm).error();
  }
}

}  // namespace mt::hal
