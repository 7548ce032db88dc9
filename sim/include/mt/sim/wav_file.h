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

// Any file libsndfile reads (WAV PCM16/PCM24/PCM32/float, FLAC, ...), any rate and channel
// count. Errors: kNotFound (no such file), kBadFormat (not audio, or empty), naming the file.
Expected<AudioClip> read_audio_file(const std::string& path);
enum class WavEncoding { kPcm16, kPcm24, kPcm32, kFloat32 };
// Writes a WAV file; 16-bit PCM is the dataset format.
Status write_wav(const std::string& path, const AudioClip& clip,
                 WavEncoding encoding = WavEncoding::kPcm16);
// Down-mixes (to mono) and resamples the whole clip; the result is as long as the input.
Expected<AudioClip> convert_clip(const AudioClip& clip, int sample_rate, int channels);

}  // namespace mt::sim
