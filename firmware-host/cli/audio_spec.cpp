#include "audio_spec.h"

#include "mt/hal/alsa_source.h"
#include "mt/sim/fault_injecting_source.h"
#include "mt/sim/sim_audio_source.h"

namespace mt::cli {

Expected<std::unique_ptr<hal::AudioSource>> make_audio_source(const std::string& spec,
                                                              const AudioSpecOptions& options) {
  std::unique_ptr<hal::AudioSource> source;
  if (spec.rfind("alsa:", 0) == 0 && spec.size() > 5) {
    hal::AlsaOptions o;
    o.pcm = spec.substr(5);
    o.config_file = options.alsa_config;
    o.wait_for_device = true;  // a headset's microphone may come and go
    source = std::make_unique<hal::AlsaSource>(o);
  } else if (spec.rfind("sim:", 0) == 0 && spec.size() > 4) {
    auto sim = sim::SimAudioSource::from_spec(spec.substr(4), {.clock = options.clock, .loop = options.loop});
    if (!sim.ok()) return sim.error();
    source = std::move(sim.value());
  } else {
    return Error(Errc::kInvalidArgument,
                 "audio source '" + spec +
                     "': expected alsa:PCM_NAME, sim:FILE.wav or sim:tone:HZ / sim:babble:SEED / "
                     "sim:noise:SEED / sim:silence");
  }
  if (options.faults.empty()) return source;
  auto script = sim::FaultScript::parse(options.faults);
  if (!script.ok()) return script.error();
  return std::unique_ptr<hal::AudioSource>(
      std::make_unique<sim::FaultInjectingSource>(std::move(source), script.value(), options.clock));
}

}  // namespace mt::cli
