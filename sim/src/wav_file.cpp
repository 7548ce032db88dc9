#include "mt/sim/wav_file.h"

#include <sndfile.h>

#include <cerrno>
#include <cmath>
#include <memory>

#include "mt/core/posix.h"
#include "mt/hal/audio_convert.h"

namespace mt::sim {
namespace {

struct SndfileCloser {
  void operator()(SNDFILE* f) const { sf_close(f); }
};
using SndfilePtr = std::unique_ptr<SNDFILE, SndfileCloser>;

}  // namespace

Expected<AudioClip> read_audio_file(const std::string& path) {
  MT_RETURN_IF_ERROR(check_regular_file(path, "audio file"));
  SF_INFO info{};
  SndfilePtr f(sf_open(path.c_str(), SFM_READ, &info));
  if (!f) {
    return Error(Errc::kBadFormat,
                 "audio file " + path + " cannot be read: " + sf_strerror(nullptr));
  }
  if (info.channels < 1 || info.samplerate < 1 || info.frames < 1) {
    return Error(Errc::kBadFormat, "audio file " + path + " is empty or has no valid format (" +
                                       std::to_string(info.samplerate) + " Hz, " +
                                       std::to_string(info.channels) + " channels, " +
                                       std::to_string(info.frames) + " frames)");
  }
  if (info.samplerate < kMinFileSampleRate || info.samplerate > kMaxFileSampleRate) {
    return Error(Errc::kBadFormat,
                 "audio file " + path + ": sample rate " + std::to_string(info.samplerate) +
                     " Hz is " + (info.samplerate < kMinFileSampleRate ? "below " : "above ") +
                     std::to_string(info.samplerate < kMinFileSampleRate ? kMinFileSampleRate
                                                                         : kMaxFileSampleRate) +
                     " Hz (allowed: " + std::to_string(kMinFileSampleRate) + ".." +
                     std::to_string(kMaxFileSampleRate) + " Hz)");
  }
  if (info.channels > kMaxFileChannels) {
    return Error(Errc::kBadFormat, "audio file " + path + ": " + std::to_string(info.channels) +
                                       " channels, more than " + std::to_string(kMaxFileChannels));
  }
  AudioClip clip;
  clip.sample_rate = info.samplerate;
  clip.channels = info.channels;
  clip.samples.resize(static_cast<std::size_t>(info.frames) *
                      static_cast<std::size_t>(info.channels));
  // Integer formats are scaled to [-1, 1); float files are clamped below.
  sf_command(f.get(), SFC_SET_NORM_FLOAT, nullptr, SF_TRUE);
  const sf_count_t got = sf_readf_float(f.get(), clip.samples.data(), info.frames);
  if (got <= 0) {
    return Error(Errc::kBadFormat,
                 "audio file " + path + ": no samples could be read: " + sf_strerror(f.get()));
  }
  clip.samples.resize(static_cast<std::size_t>(got) * static_cast<std::size_t>(info.channels));
  hal::to_float(hal::SampleFormat::kFloat32, clip.samples.data(), clip.samples.size(),
                clip.samples.data());
  return clip;
}

Status write_wav(const std::string& path, const AudioClip& clip, WavEncoding encoding) {
  if (clip.channels < 1 || clip.sample_rate < 1) {
    return Error(Errc::kInvalidArgument, "write_wav " + path + ": bad clip format");
  }
  SF_INFO info{};
  info.samplerate = clip.sample_rate;
  info.channels = clip.channels;
  switch (encoding) {
    case WavEncoding::kPcm16:
      info.format = SF_FORMAT_WAV | SF_FORMAT_PCM_16;
      break;
    case WavEncoding::kPcm24:
      info.format = SF_FORMAT_WAV | SF_FORMAT_PCM_24;
      break;
    case WavEncoding::kPcm32:
      info.format = SF_FORMAT_WAV | SF_FORMAT_PCM_32;
      break;
    case WavEncoding::kFloat32:
      info.format = SF_FORMAT_WAV | SF_FORMAT_FLOAT;
      break;
  }
  SndfilePtr f(sf_open(path.c_str(), SFM_WRITE, &info));
  if (!f) {
    return Error(Errc::kIo, "cannot create audio file " + path + ": " + sf_strerror(nullptr));
  }
  sf_command(f.get(), SFC_SET_CLIPPING, nullptr, SF_TRUE);  // saturate, never wrap around
  const auto frames = static_cast<sf_count_t>(clip.frames());
  if (sf_writef_float(f.get(), clip.samples.data(), frames) != frames) {
    return Error(Errc::kIo, "writing audio file " + path + " failed: " + sf_strerror(f.get()));
  }
  return Status::Ok();
}

Expected<AudioClip> convert_clip(const AudioClip& clip, int sample_rate, int channels) {
  if (sample_rate < 1 || channels < 1 || (channels != 1 && channels != clip.channels)) {
    return Error(Errc::kNotSupported, "cannot convert " + std::to_string(clip.channels) +
                                          "-channel audio to " + std::to_string(channels) +
                                          " channels at " + std::to_string(sample_rate) +
                                          " Hz (only down-mixing to mono)");
  }
  AudioClip out;
  out.sample_rate = sample_rate;
  out.channels = channels;
  if (clip.sample_rate == sample_rate && clip.channels == channels) {
    out.samples = clip.samples;
    return out;
  }
  // Rate conversion: mix first, then resample the whole clip and drain the filter.
  std::vector<float> mixed(clip.frames() * static_cast<std::size_t>(channels));
  hal::downmix(clip.samples.data(), clip.frames(), clip.channels, channels, mixed.data());
  if (clip.sample_rate == sample_rate) {
    out.samples = std::move(mixed);
    return out;
  }
  auto rs = hal::Resampler::create(clip.sample_rate, sample_rate, channels);
  if (!rs.ok()) return rs.error();
  MT_RETURN_IF_ERROR((*rs)->process(mixed.data(), clip.frames(), out.samples));
  MT_RETURN_IF_ERROR((*rs)->flush(out.samples));
  const auto want = static_cast<std::size_t>(std::llround(static_cast<double>(clip.frames()) *
                                                          sample_rate / clip.sample_rate)) *
                    static_cast<std::size_t>(channels);
  out.samples.resize(want, 0.0f);
  return out;
}

}  // namespace mt::sim
