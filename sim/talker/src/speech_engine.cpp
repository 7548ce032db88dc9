#include "mt/talker/speech_engine.h"

#include <algorithm>
#include <cmath>

#include "mt/core/json.h"
#include "mt/talker/festival_engine.h"
#include "mt/talker/flite_engine.h"
#include "mt/talker/speech.h"

namespace mt::talker {

Expected<const SpeechEngine*> speech_engine(Engine engine) {
  switch (engine) {
    case Engine::kEspeak: {
      auto s = Synthesizer::instance();
      if (!s.ok()) return s.error();
      return static_cast<const SpeechEngine*>(*s);
    }
    case Engine::kFlite:
      return flite_engine();
    case Engine::kFestival:
      return festival_engine();
  }
  return Error(Errc::kInvalidArgument, "unknown speech engine");
}

Expected<Utterance> synthesize(const std::string& text, const Voice& voice) {
  MT_RETURN_IF_ERROR(validate_voice(voice));
  auto engine = speech_engine(voice.engine);
  if (!engine.ok()) return engine.error().context("voice " + voice.describe());
  if (voice.shift == 1.0) return (*engine)->synthesize(text, voice);

  // speech_engine.h: speak `shift` times slower, play `shift` times faster.
  Voice slow = voice;
  slow.rate_wpm = static_cast<int>(std::lround(voice.rate_wpm / voice.shift));
  slow.shift = 1.0;
  auto u = (*engine)->synthesize(text, slow);
  if (!u.ok()) return u;
  const int in_rate = static_cast<int>(std::lround(kSpeechSampleRate * voice.shift));
  sim::AudioClip fast = std::move(u->audio);
  fast.sample_rate = in_rate;
  auto audio = sim::convert_clip(fast, kSpeechSampleRate, 1);
  if (!audio.ok()) return audio.error().context("shifting voice " + voice.describe());
  u->audio = std::move(audio).value();
  u->voice = voice;
  u->espeak_frames = 0;  // the relation of utterance.h holds without a shift only
  const double k = static_cast<double>(in_rate) / kSpeechSampleRate;  // seconds before / after
  const double d = u->duration_s();
  for (Phoneme& p : u->phonemes) {
    p.start_s = std::min(p.start_s / k, d);
    p.end_s = std::min(p.end_s / k, d);
    p.event_s = std::clamp(p.event_s / k, p.start_s, p.end_s);
  }
  // Rounding of the resampled length: the timeline still ends exactly at the audio's end.
  while (u->phonemes.size() > 1 && u->phonemes.back().start_s >= d) u->phonemes.pop_back();
  if (!u->phonemes.empty()) u->phonemes.back().end_s = d;
  return u;
}

std::string Utterance::phonemes_json() const {
  std::string s = "[";
  for (std::size_t i = 0; i < phonemes.size(); ++i) {
    const Phoneme& p = phonemes[i];
    JsonObject o;
    o.add("p", p.symbol)
        .add("s", p.start_s)
        .add("e", p.end_s)
        .add("st", p.stress)
        .add("w", p.word_start);
    if (i > 0) s += ',';
    s += o.str();
  }
  return s + "]";
}

}  // namespace mt::talker
