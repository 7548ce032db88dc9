// Reading and writing audio files with libsndfile, and converting a whole clip to the rate and
// channel count a consumer wants (hal's down-mix and libsoxr resampler).
#pragma once

#include <string>
#include <vector>

#include "mt/core/error.h"

namespace mt::sim {

struct AudioClip {
  int sample_rate = 0;
  int channels = 0;
  std::vector<float> samples;  // interleaved, [-1, 1]
  std::size_t frames() const {
    return channels > 0 ? samples.size() / static_cast<std::size_t>(channels) : 0;
  }
};

// The sample rates an audio file may have: below 8 kHz (telephone speech) no speech is
// left to animate, and resampling from 1 Hz makes no progress; 384 kHz is the highest any
// audio interface records.
inline constexpr int kMinFileSampleRate = 8000;
inline constexpr int kMaxFileSampleRate = 384000;
// The most channels a file may have (7.1 is 8; more is no recording of one voice).
inline constexpr int kMaxFileChannels = 64;

// Any file libsndfile reads (WAV PCM16/PCM24/PCM32/float, FLAC, ...) at a rate within
// [kMinFileSampleRate, kMaxFileSampleRate] with 1..kMaxFileChannels channels. Errors: kNotFound
// (no such file), kBadFormat (not audio, empty, or rate or channels out of range), naming the
// file and the value.
Expected<AudioClip> read_audio_file(const std::string& path);
enum class WavEncoding { kPcm16, kPcm24, kPcm32, kFloat32 };
// Writes a WAV file; 16-bit PCM is the dataset format.
Status write_wav(const std::string& path, const AudioClip& clip,
                 WavEncoding encoding = WavEncoding::kPcm16);
// Down-mixes (to mono) and resamples the whole clip; the result is as long as the input.
Expected<AudioClip> convert_clip(const AudioClip& clip, int sample_rate, int channels);

}  // namespace mt::sim
