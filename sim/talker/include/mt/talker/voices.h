// The voice bank of the synthetic talker: voices of its speech engines (speech_engine.h) with
// prosody settings, and their split assignment. An espeak-ng voice is an English accent and a
// voice variant from espeak-ng-data/voices/!v; a flite or festival voice is one of the engine's
// recorded speakers (Voice::variant) with pitch, rate and a frequency shift.
//
// Split rule (DESIGN.md, "Dataset on disk"): the TEST voices use voice variants (espeak-ng's
// speaker definitions: formants, pitch contour, breathiness) that no TRAIN voice uses, each
// with an accent, pitch and rate combination not in TRAIN either, so the test split measures
// generalisation to unseen speakers. VAL voices reuse TRAIN variants but with an accent,
// pitch and rate combination that no TRAIN voice has (a milder shift, for model selection).
// No (language, variant, pitch, range, rate) tuple appears in two splits.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/talker/split.h"

namespace mt::talker {

enum class Gender { kMale, kFemale };

// The speech engines (speech_engine.h).
enum class Engine { kEspeak, kFlite, kFestival };
// "espeak-ng", "flite", "festival": the names meta.json and the command line use.
const char* engine_name(Engine engine);
// The engine called `name` (engine_name's spelling); kInvalidArgument naming it otherwise.
Expected<Engine> parse_engine(const std::string& name);

struct Voice {
  std::string name;      // unique in the bank, e.g. "us-m1"
  Engine engine = Engine::kEspeak;
  std::string language;  // espeak-ng language: en-us, en-gb, en-gb-scotland, en-gb-x-rp,
                         // en-029, en-us-nyc, en-gb-x-gbclan, en-gb-x-gbcwmd; for flite and
                         // festival the speaker's accent (informational)
  std::string variant;   // espeak-ng variant: m1..m8, f1..f5, klatt..klatt4, whisper, whisperf;
                         // "" for the language's default voice. flite / festival: the speaker
                         // (SpeechEngine::speakers()), never empty
  Gender gender = Gender::kMale;
  int pitch = 50;        // base pitch, 0..99: espeak-ng's espeakPITCH; the other engines map
                         // 50 to the speaker's own and each step to 1 % of its f0
  int range = 50;        // pitch range, 0..99 (espeakRANGE); 0 is monotone; 50 the speaker's own
  int rate_wpm = 175;    // words per minute, 80..450 (espeakRATE); the other engines stretch
                         // their durations by 175 / rate_wpm
  int word_gap = 0;      // extra pause between words, units of 10 ms, 0..20 (espeakWORDGAP;
                         // espeak-ng only, 0 for the others)
  double shift = 1.0;    // every frequency (pitch and formants) times this, 0.85..1.20
                         // (speech_engine.h, synthesize()); 1 leaves the engine's sound as is
  bool breathy = false;  // a whispering/breathy variant (informational; the variant does it)
  Split split = Split::kTrain;

  // espeak-ng's voice name: the language's voice file ("en" for en-gb) plus "+variant".
  std::string espeak_name() const;
  // The recorded person behind the voice, the same across engines: "flite:kal16" and
  // "festival:kal_diphone" are both "kal" (Ken Lenzo), flite's "slt" and festival's
  // "cmu_us_slt_arctic_hts" both "slt"; espeak-ng voices are "espeak-ng:" + variant. Splits
  // are disjoint in it for the recorded engines (voices.cpp).
  std::string speaker() const;
  // One line for logs and meta.json: "us-m1 (en-us+m1, pitch 40, range 50, 170 wpm)",
  // "fl-awb (flite awb, pitch 50, range 50, 175 wpm, shift 1.05)".
  std::string describe() const;
  // meta.json form: {"name":..,"engine":..,"language":..,"variant":..,"gender":..,...}.
  std::string to_json() const;
};

// Checks ranges (pitch, range, rate, word gap, shift; rate_wpm / shift in 80..450 too) and
// that language and name (and for flite / festival the speaker) are set; errors are
// kInvalidArgument naming the voice. Does not ask the engine (speech_engine.h does that).
Status validate_voice(const Voice& voice);

// The whole bank (39 voices in a fixed order, names unique): 25 of espeak-ng (16 train, 4 val,
// 5 test), then 14 of recorded speakers (9 train: flite awb, kal16, kal and festival kal, ked;
// 2 val; 3 test: flite rms and slt, festival slt, speakers no train or val voice has).
const std::vector<Voice>& voice_bank();
// The voices assigned to `split` (see the split rule above), in bank order.
std::vector<Voice> voices_for_split(Split split);
// The bank's voice called `name`; kNotFound naming it otherwise.
Expected<Voice> find_voice(const std::string& name);

// An espeak-ng voice variant a training person's own voice may use (personal_voice).
struct Variant {
  const char* name;  // the file name in espeak-ng-data/voices/!v
  Gender gender;     // the file's "gender" line; for files without one, by its base pitch
};

// The variants of training people's own voices: every human-sounding variant of espeak-ng
// 1.51 except the TEST voices' (m5 m8 f4 klatt2 whisperf) and the whispering ones (the bank's
// us-whisper keeps its own). Left out as well: the robot and effect voices (robosoft*,
// UniRobot, anikaRobot, Demonic, Storm, Tweaky), "fast" (only a speed setting, which the
// voice's rate overrides) and "Mr serious" (a space in its name).
const std::vector<Variant>& training_variants();

// A training person's own voice (why: 16 bank voices were too few; a model trained on them
// followed unseen voices' lips badly, models/MODEL.md "Known limits"). From `base`, a TRAIN
// voice of the bank, it keeps the engine, accent (language) and word gap; an espeak-ng voice
// takes a variant of the same gender from training_variants() (a breathy base keeps its
// variant), a recorded speaker's voice keeps its speaker and moves its shift by up to ±8 %;
// both move pitch by up to ±12, range by up to ±15 and rate by up to ±15 %, all drawn from
// `seed` alone. Its
// (language, variant, pitch, range, rate, word gap) is never a VAL or TEST voice's (on such a
// clash the pitch goes up by one more, until it is none). Its name
// is base.name + "~" + variant, e.g. "us-m1~Alex", or for a recorded speaker base.name +
// "~p<pitch>-s<shift>", e.g. "fl-awb~p47-s1.03"; find_voice does not know it.
Voice personal_voice(const Voice& base, uint64_t seed);

}  // namespace mt::talker
