#include "mt/hostcommon/talker_source.h"

#include <charconv>
#include <string_view>

#include "mt/hostcommon/talker_audio.h"
#include "mt/sim/sim_audio_source.h"

namespace mt::hostcommon {
namespace {

constexpr std::string_view kPrefix = "sim:talker:";

bool parse_u64(std::string_view text, uint64_t* out) {
  const auto r = std::from_chars(text.data(), text.data() + text.size(), *out);
  return r.ec == std::errc() && r.ptr == text.data() + text.size() && !text.empty();
}

}  // namespace

Expected<std::unique_ptr<hal::AudioSource>> make_talker_source(const std::string& spec,
                                                               const AudioSpecOptions& options) {
  const std::string_view args = std::string_view(spec).substr(
      spec.rfind(kPrefix, 0) == 0 ? kPrefix.size() : spec.size());  // "SEED" or "SEED:N"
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

void register_talker_source() {
  register_audio_source(std::string(kPrefix), "sim:talker:SEED[:SENTENCES]", make_talker_source);
}

}  // namespace mt::hostcommon
