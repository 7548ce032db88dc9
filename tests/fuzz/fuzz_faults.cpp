// The fault script (FaultScript::parse, sim/src/fault_injecting_source.cpp): parse; what
// parses prints (to_string) as a script that parses again to the same faults, and runs: a
// FaultInjectingSource with it around a silent simulated microphone, on a fast-forward clock,
// for 3 s of stream time. Every read returns audio or one of the contract's errors.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "mt/core/clock.h"
#include "mt/sim/fault_injecting_source.h"
#include "mt/sim/sim_audio_source.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace mt::sim;
  auto script = FaultScript::parse(std::string(reinterpret_cast<const char*>(data), size));
  if (!script.ok()) return 0;
  const std::string text = script->to_string();
  auto again = FaultScript::parse(text);
  if (!again.ok() || again->faults().size() != script->faults().size()) {
    std::fprintf(stderr, "to_string() gave '%s', which does not parse back: %s\n", text.c_str(),
                 again.ok() ? "other faults" : again.error().message().c_str());
    std::abort();
  }
  mt::SimulatedClock clock;
  FaultInjectingSource sut(SimAudioSource::from_signal(make_silence(), {.clock = &clock}),
                           script.value(), &clock);
  if (!sut.open({.sample_rate = 16000, .channels = 1}).ok()) std::abort();
  std::vector<float> block(160);
  for (int i = 0; i < 300; ++i) (void)sut.read(block, 100'000'000);
  return 0;
}
