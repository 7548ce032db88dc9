// The voice bank of the synthetic talker: espeak-ng voices (an English accent and a voice
// variant from espeak-ng-data/voices/!v) with prosody settings, and their split assignment.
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

struct Voice {
  std::string name;      // unique in the bank, e.g. "us-m1"
  std::string language;  // espeak-ng language: en-us, en-gb, en-gb-scotland, en-gb-x-rp,
                         // en-029, en-us-nyc, en-gb-x-gbclan, en-gb-x-gbcwmd
  std::string variant;   // espeak-ng variant: m1..m8, f1..f5, klatt..klatt4, whisper, whisperf;
                         // "" for the language's default voice
  Gender gender = Gender::kMale;
  int pitch = 50;        // espeak-ng base pitch, 0..99 (espeakPITCH)
  int range = 50;        // pitch range, 0..99 (espeakRANGE); 0 is monotone
  int rate_wpm = 175;    // words per minute, 80..450 (espeakRATE)
  int word_gap = 0;      // extra pause between words, units of 10 ms, 0..20 (espeakWORDGAP)
  bool breathy = false;  // a whispering/breathy variant (informational; the variant does it)
  Split split = Split::kTrain;

  // espeak-ng's voice name: the language's voice file ("en" for en-gb) plus "+variant".
  std::string espeak_name() const;
  // One line for logs and meta.json: "us-m1 (en-us+m1, pitch 40, range 50, 170 wpm)".
  std::string describe() const;
  // meta.json form: {"name":..,"language":..,"variant":..,"gender":..,"pitch":..,...}.
  std::string to_json() const;
};

// Checks ranges (pitch, range, rate, word gap) and that language and name are set; errors are
// kInvalidArgument naming the voice. Does not ask espeak-ng (speech.h does that).
Status validate_voice(const Voice& voice);

// The whole bank (25 voices: 16 train, 4 val, 5 test, in a fixed order; names unique).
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
// voice of the bank, it keeps the accent (language) and word gap; it takes a variant of the
// same gender from training_variants() (a breathy base keeps its variant), and moves pitch by
// up to ±12, range by up to ±15 and rate by up to ±15 %, all drawn from `seed` alone. Its
// (language, variant, pitch, range, rate, word gap) is never a VAL or TEST voice's (on such a
// clash the pitch goes up by one more, until it is none). Its name
// is base.name + "~" + variant, e.g. "us-m1~Alex"; find_voice does not know it.
Voice personal_voice(const Voice& base, uint64_t seed);

}  // namespace mt::talker
