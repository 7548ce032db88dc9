// The signal spec (sim/src/signal.cpp, "tone:HZ[:AMPLITUDE]", "noise[:SEED]", ...): parse, and
// what parses is opened as a simulated microphone at the rate the first byte picks and read on
// a fast-forward clock: the samples are finite and within [-1, 1], or the rate is refused.
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <vector>

#include "mt/core/clock.h"
#include "mt/sim/signal.h"
#include "mt/sim/sim_audio_source.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static constexpr int kRates[] = {8000, 16000, 44100, 48000};
  const int rate = kRates[data[0] % 4];
  auto signal = mt::sim::parse_signal(std::string(reinterpret_cast<const char*>(data) + 1, size - 1));
  if (!signal.ok()) return 0;
  (void)(*signal)->describe();
  mt::SimulatedClock clock;
  auto sut = mt::sim::SimAudioSource::from_signal(std::move(signal.value()), {.clock = &clock});
  if (!sut->open({.sample_rate = rate, .channels = 2}).ok()) return 0;
  std::vector<float> block(2 * 480);
  for (int i = 0; i < 3; ++i) {
    auto got = sut->read(block, 1'000'000'000);
    if (!got.ok()) std::abort();  // a signal never fails once open
    for (float s : block)
      if (!std::isfinite(s) || std::fabs(s) > 1.0f) std::abort();
  }
  return 0;
}
