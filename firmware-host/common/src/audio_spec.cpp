#include "mt/hostcommon/audio_spec.h"

#include <charconv>

#include "mt/hal/alsa_source.h"
#include "mt/hostcommon/talker_audio.h"
#include "mt/sim/fault_injecting_source.h"
#include "mt/sim/sim_audio_source.h"

namespace mt::hostcommon {
namespace {

constexpr const char* kExpected =
    "expected alsa:PCM_NAME, sim:FILE.wav, sim:talker:SEED[:SENTENCES] or sim:tone:HZ / "
    "sim:babble:SEED / sim:noise:SEED / sim:silence";

bool parse_u64(std::string_view text, uint64_t* out) {
  const auto r = std::from_chars(text.data(), text.data() + text.size(), *out);
  return r.ec == std::errc() && r.ptr == text.data() + text.size() && !text.empty();
}

// "SEED" or "SEED:SENTENCES" after "sim:talker:".
Expected<std::unique_ptr<hal::AudioSource>> make_talker_source(const std::string& spec,
                                                               std::string_view args,
                                                               const AudioSpecOptions& options) {
  TalkerAudioOptions to;
  uint64_t seed = 0, sentences = static_cast<uint64_t>(to.sentences);
  const auto colon = args.find(':');
  if (!parse_u64(args.substr(0, colon), &seed) ||
      (colon != std::string_view::npos &&
       (!parse_u64(args.substr(colon + 1), &sentences) || sentences < 1 || sentences > 100)))
    return Error(Errc::kInvalidArgument, "audio source '" + spec +
                                             "': expected sim:talker:SEED or "
                                             "sim:talker:SEED:SENTENCES (1..100)");
  to.sentences = static_cast<int>(sentences);
  auto speech = make_talker_audio(seed, to);
  if (!speech.ok()) return speech.error().context("audio source '" + spec + "'");
  return std::unique_ptr<hal::AudioSource>(sim::SimAudioSource::from_clip(
      std::move(speech->audio), "talker:" + std::string(args) + " (" + speech->voice.name + ")",
      {.clock = options.clock, .loop = options.loop}));
}

}  // namespace

Expected<std::unique_ptr<hal::AudioSource>> make_audio_source(const std::string& spec,
                                                              const AudioSpecOptions& options) {
  std::unique_ptr<hal::AudioSource> source;
  if (spec.rfind("alsa:", 0) == 0 && spec.size() > 5) {
    hal::AlsaOptions o;
    o.pcm = spec.substr(5);
    o.config_file = options.alsa_config;
    o.wait_for_device = true;  // a headset's microphone may come and go
    source = std::make_unique<hal::AlsaSource>(o);
  } else if (spec.rfind("sim:talker:", 0) == 0) {
    auto talker = make_talker_source(spec, std::string_view(spec).substr(11), options);
    if (!talker.ok()) return talker.error();
    source = std::move(talker.value());
  } else if (spec.rfind("sim:", 0) == 0 && spec.size() > 4) {
    auto sim = sim::SimAudioSource::from_spec(spec.substr(4),
                                              {.clock = options.clock, .loop = options.loop});
    if (!sim.ok()) return sim.error();
    source = std::move(sim.value());
  } else {
    return Error(Errc::kInvalidArgument, "audio source '" + spec + "': " + kExpected);
  }
  if (options.faults.empty()) return source;
  auto script = sim::FaultScript::parse(options.faults);
  if (!script.ok()) return script.error();
  return std::unique_ptr<hal::AudioSource>(std::make_unique<sim::FaultInjectingSource>(
      std::move(source), script.value(), options.clock));
}

}  // namespace mt::hostcommon
