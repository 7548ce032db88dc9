#include "mt/hostcommon/talker_audio.h"

#include <cmath>

#include "mt/talker/sentences.h"
#include "mt/talker/voices.h"

namespace mt::hostcommon {
namespace {

void append_silence(sim::AudioClip& clip, double seconds) {
  clip.samples.resize(clip.samples.size() +
                      static_cast<std::size_t>(std::lround(seconds * talker::kSpeechSampleRate)));
}

}  // namespace

Expected<TalkerAudio> make_talker_audio(uint64_t seed, const TalkerAudioOptions& options) {
  if (options.sentences < 1 || options.sentences > 100)
    return Error(Errc::kInvalidArgument, "talker: " + std::to_string(options.sentences) +
                                             " sentences is out of range (1..100)");
  if (!(options.lead_in_s >= 0 && options.lead_in_s <= 10) ||
      !(options.pause_s >= 0 && options.pause_s <= 10))
    return Error(Errc::kInvalidArgument, "talker: lead-in and pause must be within 0..10 s");
  const std::vector<talker::Voice> voices = talker::voices_for_split(talker::Split::kTest);
  if (voices.empty()) return Error(Errc::kInternal, "talker: the voice bank has no test voices");
  auto sentences = talker::SentenceGenerator::create(seed, talker::Split::kTest);
  if (!sentences.ok()) return sentences.error().context("talker");
  TalkerAudio out;
  out.voice = voices[seed % voices.size()];
  // The voice's engine starts here, before the caller's threads where it can (speech.h).
  auto engine = talker::speech_engine(out.voice.engine);
  if (!engine.ok()) return engine.error().context("talker seed " + std::to_string(seed));
  out.audio.sample_rate = talker::kSpeechSampleRate;
  out.audio.channels = 1;
  append_silence(out.audio, options.lead_in_s);
  for (int i = 0; i < options.sentences; ++i) {
    auto u = talker::synthesize(sentences->next(), out.voice);
    if (!u.ok()) return u.error().context("talker seed " + std::to_string(seed));
    out.starts.push_back(out.audio.samples.size());
    out.audio.samples.insert(out.audio.samples.end(), u->audio.samples.begin(),
                             u->audio.samples.end());
    append_silence(out.audio, options.pause_s);
    out.utterances.push_back(std::move(*u));
  }
  return out;
}

}  // namespace mt::hostcommon
