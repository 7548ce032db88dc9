// The audio-file path (sim/src/wav_file.cpp): bytes → a file → read_audio_file (libsndfile,
// any format it recognises) → convert_clip (hal's down-mix, libsoxr) to 16 kHz mono, what the
// simulated microphone does with sim:FILE.wav. A clip read has samples in [-1, 1]; a
// conversion keeps the clip's duration.
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "fuzz_util.h"
#include "mt/sim/wav_file.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  const mt::fuzz::InputFile file(data, size, ".wav");
  auto clip = mt::sim::read_audio_file(file.path());
  if (!clip.ok()) return 0;
  for (float s : clip->samples)
    if (!(std::fabs(s) <= 1.0f)) std::abort();
  auto converted = mt::sim::convert_clip(clip.value(), 16000, 1);
  if (!converted.ok()) return 0;
  if (converted->channels != 1 || converted->sample_rate != 16000) std::abort();
  const double expected = double(clip->frames()) * 16000.0 / clip->sample_rate;
  if (std::fabs(double(converted->frames()) - expected) > 2.0) std::abort();
  return 0;
}
