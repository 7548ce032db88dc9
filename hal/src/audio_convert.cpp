#include "mt/hal/audio_convert.h"

#include <soxr.h>

#include <algorithm>
#include <cmath>
#include <cstring>

namespace mt::hal {

const char* sample_format_name(SampleFormat format) {
  switch (format) {
    case SampleFormat::kS16: return "s16";
    case SampleFormat::kS32: return "s32";
    case SampleFormat::kFloat32: return "float";
  }
  return "?";
}

std::size_t sample_format_bytes(SampleFormat format) {
  return format == SampleFormat::kS16 ? 2 : 4;
}

void to_float(SampleFormat format, const void* in, std::size_t samples, float* out) {
  switch (format) {
    case SampleFormat::kS16: {
      const auto* p = static_cast<const int16_t*>(in);
      for (std::size_t i = 0; i < samples; ++i) out[i] = static_cast<float>(p[i]) * (1.0f / 32768.0f);
      break;
    }
    case SampleFormat::kS32: {
      const auto* p = static_cast<const int32_t*>(in);
      for (std::size_t i = 0; i < samples; ++i) {
        out[i] = static_cast<float>(static_cast<double>(p[i]) * (1.0 / 2147483648.0));
      }
      break;
    }
    case SampleFormat::kFloat32: {
      const auto* p = static_cast<const float*>(in);
      for (std::size_t i = 0; i < samples; ++i) {
        // NaN or infinity from a broken device becomes silence rather than poisoning the model.
        out[i] = std::isfinite(p[i]) ? std::clamp(p[i], -1.0f, 1.0f) : 0.0f;
      }
      break;
    }
  }
}

void downmix(const float* in, std::size_t frames, int in_channels, int out_channels, float* out) {
  if (in_channels == out_channels) {
    std::memcpy(out, in, frames * static_cast<std::size_t>(in_channels) * sizeof(float));
    return;
  }
  const float scale = 1.0f / static_cast<float>(in_channels);
  for (std::size_t f = 0; f < frames; ++f) {
    float sum = 0.0f;
    for (int c = 0; c < in_channels; ++c) sum += in[f * static_cast<std::size_t>(in_channels) + c];
    out[f] = sum * scale;
  }
}

// ---------------------------------------------------------------------------------------------

struct Resampler::Impl {
  soxr_t soxr = nullptr;
  ~Impl() {
    if (soxr) soxr_delete(soxr);
  }
};

Expected<std::unique_ptr<Resampler>> Resampler::create(double in_rate, double out_rate,
                                                       int channels) {
  if (!(in_rate > 0) || !(out_rate > 0) || channels < 1) {
    return Error(Errc::kInvalidArgument, "resampler: bad rates " + std::to_string(in_rate) +
                                             " -> " + std::to_string(out_rate) + " Hz or " +
                                             std::to_string(channels) + " channels");
  }
  std::unique_ptr<Resampler> r(new Resampler());
  r->impl_ = std::make_unique<Impl>();
  r->channels_ = channels;
  r->ratio_ = out_rate / in_rate;
  soxr_error_t err = nullptr;
  const soxr_io_spec_t io = soxr_io_spec(SOXR_FLOAT32_I, SOXR_FLOAT32_I);
  const soxr_quality_spec_t quality = soxr_quality_spec(SOXR_HQ, 0);
  const soxr_runtime_spec_t runtime = soxr_runtime_spec(1);
  r->impl_->soxr = soxr_create(in_rate, out_rate, static_cast<unsigned>(channels), &err, &io,
                               &quality, &runtime);
  if (err != nullptr || r->impl_->soxr == nullptr) {
    return Error(Errc::kInternal, std::string("soxr_create(") + std::to_string(in_rate) + ", " +
                                      std::to_string(out_rate) + ") failed: " + (err ? err : "?"));
  }
  return r;
}

Resampler::~Resampler() = default;

Status Resampler::process(const float* in, std::size_t frames, std::vector<float>& out) {
  const auto ch = static_cast<std::size_t>(channels_);
  std::size_t done_in = 0;
  // With in == nullptr soxr drains its filter (end of input).
  const bool draining = (in == nullptr);
  for (int guard = 0; guard < 1000; ++guard) {
    const std::size_t room =
        static_cast<std::size_t>(std::ceil(static_cast<double>(frames - done_in) * ratio_)) + 256;
    const std::size_t old = out.size();
    out.resize(old + room * ch);
    std::size_t idone = 0, odone = 0;
    soxr_error_t err = soxr_process(impl_->soxr, draining ? nullptr : in + done_in * ch,
                                    frames - done_in, &idone, out.data() + old, room, &odone);
    out.resize(old + odone * ch);
    if (err != nullptr) return Error(Errc::kInternal, std::string("soxr_process failed: ") + err);
    done_in += idone;
    if (draining ? odone == 0 : (done_in >= frames && odone < room)) return Status::Ok();
  }
  return Error(Errc::kInternal, "soxr_process made no progress");
}

Status Resampler::flush(std::vector<float>& out) { return process(nullptr, 0, out); }

void Resampler::clear() { soxr_clear(impl_->soxr); }

// ---------------------------------------------------------------------------------------------

Expected<std::unique_ptr<CaptureConverter>> CaptureConverter::create(int in_rate, int in_channels,
                                                                     int out_rate,
                                                                     int out_channels) {
  if (in_rate <= 0 || out_rate <= 0 || in_channels < 1 || out_channels < 1) {
    return Error(Errc::kInvalidArgument, "converter: bad format " + std::to_string(in_rate) +
                                             " Hz " + std::to_string(in_channels) + " ch -> " +
                                             std::to_string(out_rate) + " Hz " +
                                             std::to_string(out_channels) + " ch");
  }
  if (out_channels != 1 && out_channels != in_channels) {
    return Error(Errc::kNotSupported, "cannot deliver " + std::to_string(out_channels) +
                                          " channels from a " + std::to_string(in_channels) +
                                          "-channel device (only down-mixing to mono)");
  }
  std::unique_ptr<CaptureConverter> c(new CaptureConverter());
  c->in_rate_ = in_rate;
  c->in_channels_ = in_channels;
  c->out_rate_ = out_rate;
  c->out_channels_ = out_channels;
  if (in_rate != out_rate) {
    auto r = Resampler::create(in_rate, out_rate, out_channels);
    if (!r.ok()) return r.error();
    c->resampler_ = std::move(r.value());
  }
  return c;
}

Status CaptureConverter::push(const float* interleaved, std::size_t frames, int64_t capture_ns) {
  if (frames == 0) return Status::Ok();
  // The newest block anchors the mapping from device frames to capture time.
  anchor_capture_ns_ = capture_ns;
  anchor_frame_ = in_frames_since_restart_;
  in_frames_since_restart_ += frames;
  const auto out_ch = static_cast<std::size_t>(out_channels_);
  if (read_ > 0 && read_ * 2 >= fifo_.size()) {
    fifo_.erase(fifo_.begin(), fifo_.begin() + static_cast<std::ptrdiff_t>(read_));
    read_ = 0;
  }
  if (!resampler_) {
    const std::size_t old = fifo_.size();
    fifo_.resize(old + frames * out_ch);
    downmix(interleaved, frames, in_channels_, out_channels_, fifo_.data() + old);
    return Status::Ok();
  }
  mixed_.resize(frames * out_ch);
  downmix(interleaved, frames, in_channels_, out_channels_, mixed_.data());
  return resampler_->process(mixed_.data(), frames, fifo_);
}

uint64_t CaptureConverter::discontinuity(uint64_t lost_device_frames) {
  // Queued output is dropped with the lost stretch: after the restart its capture times could
  // no longer be derived. Samples inside the resampler's filter are dropped too (a few ms).
  const uint64_t dropped = available();
  const auto lost_out = static_cast<uint64_t>(std::llround(
      static_cast<double>(lost_device_frames) * out_rate_ / static_cast<double>(in_rate_)));
  position_base_ += out_frames_pulled_ + dropped + lost_out;
  out_frames_pulled_ = 0;
  in_frames_since_restart_ = 0;
  anchor_frame_ = 0;
  if (resampler_) resampler_->clear();
  fifo_.clear();
  read_ = 0;
  return dropped + lost_out;
}

std::size_t CaptureConverter::pull(std::span<float> out, int64_t* capture_ns, uint64_t* position) {
  const auto out_ch = static_cast<std::size_t>(out_channels_);
  const std::size_t n = std::min(available(), out.size() / out_ch);
  if (n == 0) return 0;
  std::memcpy(out.data(), fifo_.data() + read_, n * out_ch * sizeof(float));
  read_ += n * out_ch;
  // Output frame k ↔ device frame k · in_rate / out_rate (soxr keeps time aligned).
  const double in_frame = static_cast<double>(out_frames_pulled_) * in_rate_ / out_rate_;
  const double offset_s = (in_frame - static_cast<double>(anchor_frame_)) / in_rate_;
  // Device clocks jitter (and an unpaced PCM such as `null` has no clock at all): keep
  // capture times non-decreasing.
  last_capture_ns_ =
      std::max(last_capture_ns_, anchor_capture_ns_ + static_cast<int64_t>(std::llround(offset_s * 1e9)));
  if (capture_ns) *capture_ns = last_capture_ns_;
  if (position) *position = position_base_ + out_frames_pulled_;
  out_frames_pulled_ += n;
  return n;
}

void CaptureConverter::reset() {
  if (resampler_) resampler_->clear();
  fifo_.clear();
  read_ = 0;
  out_frames_pulled_ = 0;
  position_base_ = 0;
  in_frames_since_restart_ = 0;
  anchor_capture_ns_ = 0;
  anchor_frame_ = 0;
  last_capture_ns_ = 0;
}

}  // namespace mt::hal
