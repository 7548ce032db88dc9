// Synthetic test signals for the simulated microphone. Every signal is a pure function of the
// stream position, so a seeded signal gives the same samples however it is cut into blocks.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "mt/core/error.h"

namespace mt::sim {

class Signal {
 public:
  virtual ~Signal() = default;
  // Writes `frames` interleaved frames starting at stream frame `position`; every channel
  // carries the same signal.
  virtual void render(float* out, std::size_t frames, int sample_rate, int channels,
                      uint64_t position) const = 0;
  virtual std::string describe() const = 0;
  // Whether the signal can be rendered at `sample_rate`: kInvalidArgument naming the signal
  // and the allowed range if not (a tone must lie below the Nyquist frequency, else it
  // aliases). SimAudioSource calls it when opened.
  virtual Status check_rate(int sample_rate) const;
};

std::unique_ptr<Signal> make_sine(double hz, double amplitude = 0.5);
std::unique_ptr<Signal> make_silence();
// Uniform white noise in [-amplitude, amplitude] from a counter-based hash of (seed, position).
std::unique_ptr<Signal> make_noise(uint64_t seed, double amplitude = 0.3);
// Speech-like babble: a glottal buzz (seeded pitch 90..220 Hz) shaped into 3-8 Hz syllables,
// in phrases of 1-3 s separated by 0.3-1 s pauses. For voice-activity and latency tests; it is
// not speech and drives no lips.
std::unique_ptr<Signal> make_babble(uint64_t seed);

// "tone:HZ[:AMPLITUDE]", "silence", "noise[:SEED]", "babble[:SEED]". Errors name the text:
// a frequency that is not positive and finite, an amplitude outside 0..1, a seed that is not
// a whole number in 0..2^64-1. The tone's upper bound depends on the rate: check_rate().
Expected<std::unique_ptr<Signal>> parse_signal(const std::string& spec);

}  // namespace mt::sim
