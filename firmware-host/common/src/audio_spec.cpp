#include "mt/hostcommon/audio_spec.h"

#include <algorithm>
#include <vector>

#include "mt/hal/alsa_source.h"
#include "mt/sim/fault_injecting_source.h"
#include "mt/sim/sim_audio_source.h"

namespace mt::hostcommon {
namespace {

struct Registered {
  std::string prefix, usage;
  AudioSourceMaker make;
};

std::vector<Registered>& registry() {
  static std::vector<Registered> r;
  return r;
}

std::string expected_specs() {
  std::string e = "expected alsa:PCM_NAME, sim:FILE.wav";
  for (const Registered& r : registry()) e += ", " + r.usage;
  return e + " or sim:tone:HZ / sim:babble:SEED / sim:noise:SEED / sim:silence";
}

}  // namespace

void register_audio_source(const std::string& prefix, const std::string& usage,
                           AudioSourceMaker make) {
  auto& r = registry();
  auto it =
      std::find_if(r.begin(), r.end(), [&](const Registered& x) { return x.prefix == prefix; });
  if (it != r.end()) {
    *it = {prefix, usage, make};
  } else {
    r.push_back({prefix, usage, make});
  }
}

Expected<std::unique_ptr<hal::AudioSource>> make_audio_source(const std::string& spec,
                                                              const AudioSpecOptions& options) {
  std::unique_ptr<hal::AudioSource> source;
  const auto& reg = registry();
  const auto maker = std::find_if(
      reg.begin(), reg.end(), [&](const Registered& r) { return spec.rfind(r.prefix, 0) == 0; });
  if (maker != reg.end()) {
    auto made = maker->make(spec, options);
    if (!made.ok()) return made.error();
    source = std::move(made.value());
  } else if (spec.rfind("alsa:", 0) == 0 && spec.size() > 5) {
    hal::AlsaOptions o;
    o.pcm = spec.substr(5);
    o.config_file = options.alsa_config;
    o.wait_for_device = true;  // a headset's microphone may come and go
    source = std::make_unique<hal::AlsaSource>(o);
  } else if (spec.rfind("sim:talker:", 0) == 0) {
    return Error(Errc::kInvalidArgument,
                 "audio source '" + spec +
                     "': the synthetic talker belongs to the lab and is not part of this "
                     "program; give a recording as sim:FILE.wav (a dataset sequence's audio.wav "
                     "is one)");
  } else if (spec.rfind("sim:", 0) == 0 && spec.size() > 4) {
    auto sim = sim::SimAudioSource::from_spec(spec.substr(4),
                                              {.clock = options.clock, .loop = options.loop});
    if (!sim.ok()) return sim.error();
    source = std::move(sim.value());
  } else {
    return Error(Errc::kInvalidArgument, "audio source '" + spec + "': " + expected_specs());
  }
  if (options.faults.empty()) return source;
  auto script = sim::FaultScript::parse(options.faults);
  if (!script.ok()) return script.error();
  return std::unique_ptr<hal::AudioSource>(std::make_unique<sim::FaultInjectingSource>(
      std::move(source), script.value(), options.clock));
}

}  // namespace mt::hostcommon
