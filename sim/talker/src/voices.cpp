#include "mt/talker/voices.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "mt/core/json.h"

namespace mt::talker {
namespace {

Voice make(const char* name, const char* language, const char* variant, Gender gender, int pitch,
           int range, int rate, Split split, int word_gap = 0, bool breathy = false) {
  Voice v;
  v.name = name;
  v.language = language;
  v.variant = variant;
  v.gender = gender;
  v.pitch = pitch;
  v.range = range;
  v.rate_wpm = rate;
  v.word_gap = word_gap;
  v.breathy = breathy;
  v.split = split;
  return v;
}

// A voice of a recorded speaker (flite, festival): the speaker's accent, pitch and range as
// voices.h maps them, a rate, and a frequency shift.
Voice recorded(const char* name, Engine engine, const char* language, const char* speaker,
               Gender gender, int pitch, int range, int rate, double shift, Split split) {
  Voice v = make(name, language, speaker, gender, pitch, range, rate, split);
  v.engine = engine;
  v.shift = shift;
  return v;
}

std::vector<Voice> build_bank() {
  constexpr Gender M = Gender::kMale;
  constexpr Gender F = Gender::kFemale;
  constexpr Split kTr = Split::kTrain;
  constexpr Split kVa = Split::kVal;
  constexpr Split kTe = Split::kTest;
  constexpr Engine kFl = Engine::kFlite;
  constexpr Engine kFe = Engine::kFestival;
  return {
      // TRAIN: variants m1 m2 m3 m4 m6 m7 f1 f2 f3 f5 klatt klatt3 whisper.
      make("us-m1", "en-us", "m1", M, 40, 50, 170, kTr),
      make("us-f1", "en-us", "f1", F, 60, 60, 165, kTr),
      make("us-klatt", "en-us", "klatt", M, 45, 45, 175, kTr),
      make("us-whisper", "en-us", "whisper", M, 50, 30, 150, kTr, 0, true),
      make("gb-m3", "en-gb", "m3", M, 45, 40, 160, kTr),
      make("gb-f2", "en-gb", "f2", F, 65, 70, 175, kTr),
      make("sc-m2", "en-gb-scotland", "m2", M, 35, 45, 150, kTr),
      make("rp-f3", "en-gb-x-rp", "f3", F, 55, 50, 180, kTr),
      make("car-m4", "en-029", "m4", M, 50, 60, 155, kTr),
      make("nyc-f5", "en-us-nyc", "f5", F, 62, 55, 190, kTr),
      make("lan-m7", "en-gb-x-gbclan", "m7", M, 30, 40, 165, kTr),
      make("wmd-f1", "en-gb-x-gbcwmd", "f1", F, 70, 60, 170, kTr),
      make("us-m6-fast", "en-us", "m6", M, 38, 70, 220, kTr),
      make("gb-klatt3-gap", "en-gb", "klatt3", M, 48, 55, 145, kTr, 1),
      make("us-f2-slow", "en-us", "f2", F, 58, 40, 130, kTr),
      make("rp-m1", "en-gb-x-rp", "m1", M, 42, 35, 185, kTr),
      // VAL: TRAIN variants, accent/pitch/rate combinations not in TRAIN.
      make("val-sc-f3", "en-gb-scotland", "f3", F, 60, 55, 170, kVa),
      make("val-car-m6", "en-029", "m6", M, 44, 50, 185, kVa),
      make("val-nyc-m2", "en-us-nyc", "m2", M, 36, 60, 160, kVa),
      make("val-lan-f2", "en-gb-x-gbclan", "f2", F, 64, 45, 155, kVa),
      // TEST: variants no TRAIN or VAL voice uses (m5 m8 f4 klatt2 whisperf).
      make("test-us-m5", "en-us", "m5", M, 46, 55, 175, kTe),
      make("test-gb-f4", "en-gb", "f4", F, 66, 65, 165, kTe),
      make("test-sc-m8", "en-gb-scotland", "m8", M, 34, 50, 160, kTe),
      make("test-rp-whisperf", "en-gb-x-rp", "whisperf", F, 60, 40, 150, kTe, 0, true),
      make("test-wmd-klatt2", "en-gb-x-gbcwmd", "klatt2", M, 50, 60, 170, kTe),
      // Recorded speakers (flite, festival). TRAIN: awb (flite), kal (flite kal16 and kal, the
      // same speaker in festival's kal_diphone) and ked (festival). All three are men; the
      // frequency shift (voices.h) makes some sound like smaller speakers.
      recorded("fl-awb", kFl, "en-gb-scotland", "awb", M, 50, 50, 175, 1.0, kTr),
      recorded("fl-awb-up", kFl, "en-gb-scotland", "awb", F, 62, 60, 165, 1.16, kTr),
      recorded("fl-kal16", kFl, "en-us", "kal16", M, 50, 50, 175, 1.0, kTr),
      recorded("fl-kal16-low", kFl, "en-us", "kal16", M, 44, 40, 185, 0.94, kTr),
      recorded("fl-kal", kFl, "en-us", "kal", M, 52, 55, 160, 1.0, kTr),
      recorded("fe-kal", kFe, "en-us", "kal_diphone", M, 50, 50, 175, 1.0, kTr),
      recorded("fe-kal-up", kFe, "en-us", "kal_diphone", F, 60, 60, 155, 1.14, kTr),
      recorded("fe-ked", kFe, "en-us", "ked_diphone", M, 50, 50, 175, 1.0, kTr),
      recorded("fe-ked-up", kFe, "en-us", "ked_diphone", F, 64, 45, 185, 1.18, kTr),
      // VAL: TRAIN speakers with settings no TRAIN voice has.
      recorded("val-fl-awb", kFl, "en-gb-scotland", "awb", M, 44, 45, 185, 0.97, kVa),
      recorded("val-fe-ked", kFe, "en-us", "ked_diphone", M, 55, 55, 165, 1.05, kVa),
      // TEST: speakers no TRAIN or VAL voice has (rms, and slt in both engines).
      recorded("test-fl-rms", kFl, "en-us", "rms", M, 50, 50, 175, 1.0, kTe),
      recorded("test-fl-slt", kFl, "en-us", "slt", F, 50, 50, 170, 1.0, kTe),
      recorded("test-fe-slt", kFe, "en-us", "cmu_us_slt_arctic_hts", F, 50, 50, 175, 1.0, kTe),
  };
}

// SplitMix64 (Steele, Lea, Flood 2014): the next state and a well-mixed output.
uint64_t splitmix(uint64_t& state) {
  uint64_t z = (state += 0x9e3779b97f4a7c15ull);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
  return z ^ (z >> 31);
}

// An integer in [lo, hi], from `state`.
int uniform_int(uint64_t& state, int lo, int hi) {
  return lo + static_cast<int>(splitmix(state) % static_cast<uint64_t>(hi - lo + 1));
}

bool same_settings(const Voice& a, const Voice& b) {
  return a.engine == b.engine && a.language == b.language && a.variant == b.variant &&
         a.pitch == b.pitch && a.range == b.range && a.rate_wpm == b.rate_wpm &&
         a.word_gap == b.word_gap && a.shift == b.shift;
}

}  // namespace

const std::vector<Variant>& training_variants() {
  constexpr Gender M = Gender::kMale;
  constexpr Gender F = Gender::kFemale;
  static const std::vector<Variant> variants = {
      {"m1", M}, {"m2", M}, {"m3", M}, {"m4", M}, {"m6", M}, {"m7", M},
      {"f1", F}, {"f2", F}, {"f3", F}, {"f5", F},
      {"klatt", M}, {"klatt3", M}, {"klatt4", M}, {"klatt5", M}, {"klatt6", M},
      {"Alex", M}, {"Alicia", F}, {"Andrea", F}, {"Andy", M}, {"Annie", F},
      {"AnxiousAndy", M}, {"Denis", M}, {"Diogo", M}, {"Gene", M}, {"Gene2", M},
      {"Henrique", M}, {"Hugo", M}, {"Jacky", M}, {"Lee", M}, {"Marco", M},
      {"Mario", M}, {"Michael", M}, {"Mike", M}, {"Nguyen", M}, {"RicishayMax", M},
      {"RicishayMax2", M}, {"RicishayMax3", M}, {"adam", M}, {"anika", F},
      {"announcer", M}, {"antonio", M}, {"aunty", F}, {"belinda", F}, {"benjamin", M},
      {"boris", M}, {"caleb", M}, {"croak", M}, {"david", M}, {"ed", M}, {"edward", M},
      {"edward2", M}, {"grandma", F}, {"grandpa", M}, {"gustave", M},
      {"iven", M}, {"iven2", M}, {"iven3", M}, {"iven4", M}, {"john", M},
      {"kaukovalta", M}, {"linda", F}, {"marcelo", M}, {"max", M}, {"michel", M},
      {"miguel", M}, {"norbert", M}, {"pablo", M}, {"paul", M}, {"pedro", M},
      {"quincy", M}, {"rob", M}, {"robert", M}, {"sandro", M}, {"shelby", F},
      {"steph", F}, {"steph2", F}, {"steph3", F}, {"travis", M}, {"victor", M},
      {"zac", F},
  };
  return variants;
}

Voice personal_voice(const Voice& base, uint64_t seed) {
  uint64_t state = seed ^ 0x70e250a1u;
  Voice v = base;
  const bool espeak = base.engine == Engine::kEspeak;
  if (espeak && !base.breathy) {
    std::vector<const Variant*> pool;
    for (const Variant& var : training_variants()) {
      if (var.gender == base.gender) pool.push_back(&var);
    }
    v.variant = pool[splitmix(state) % pool.size()]->name;
  }
  v.pitch = std::clamp(base.pitch + uniform_int(state, -12, 12), 0, 99);
  v.range = std::clamp(base.range + uniform_int(state, -15, 15), 0, 99);
  const int step = std::max(1, base.rate_wpm * 15 / 100);
  v.rate_wpm = std::clamp(base.rate_wpm + uniform_int(state, -step, step), 80, 450);
  if (!espeak) {
    // A recorded speaker keeps its speaker; the shift moves by up to ±8 % (in 1 % steps).
    v.shift = std::clamp(std::round(base.shift * (100 + uniform_int(state, -8, 8))) / 100.0,
                         0.85, 1.20);
  }
  // Another split's settings exactly: move the pitch (the test variants are never drawn, so
  // only a VAL voice can be met, and only when its variant was drawn).
  for (bool clash = true; clash;) {
    clash = false;
    for (const Voice& other : voice_bank()) {
      if (other.split != Split::kTrain && same_settings(v, other)) {
        v.pitch = (v.pitch + 1) % 100;
        clash = true;
      }
    }
  }
  if (espeak) {
    v.name = base.name + "~" + v.variant;
  } else {
    char buf[32];
    std::snprintf(buf, sizeof(buf), "~p%d-s%.2f", v.pitch, v.shift);
    v.name = base.name + buf;
  }
  return v;
}

const char* engine_name(Engine engine) {
  switch (engine) {
    case Engine::kEspeak:
      return "espeak-ng";
    case Engine::kFlite:
      return "flite";
    case Engine::kFestival:
      return "festival";
  }
  return "?";
}

Expected<Engine> parse_engine(const std::string& name) {
  for (Engine e : {Engine::kEspeak, Engine::kFlite, Engine::kFestival}) {
    if (name == engine_name(e)) return e;
  }
  return Error(Errc::kInvalidArgument,
               "no speech engine \"" + name + "\" (the engines: espeak-ng, flite, festival)");
}

std::string Voice::speaker() const {
  if (engine == Engine::kEspeak) return std::string("espeak-ng:") + variant;
  // The same recorded person in both engines (the voices' own documentation: kal and
  // kal_diphone are Ken Lenzo's diphones, slt and cmu_us_slt_arctic_hts CMU ARCTIC's slt).
  if (variant == "kal" || variant == "kal16" || variant == "kal_diphone") return "kal";
  if (variant == "slt" || variant == "cmu_us_slt_arctic_hts") return "slt";
  if (variant == "ked_diphone") return "ked";
  return variant;
}

std::string Voice::espeak_name() const {
  // espeak-ng 1.51 calls its British English voice file "en"; "en-gb" is not a voice name.
  const std::string base = language == "en-gb" ? "en" : language;
  return variant.empty() ? base : base + "+" + variant;
}

std::string Voice::describe() const {
  const std::string who =
      engine == Engine::kEspeak ? espeak_name() : std::string(engine_name(engine)) + " " + variant;
  std::string s = name + " (" + who + ", pitch " + std::to_string(pitch) + ", range " +
                  std::to_string(range) + ", " + std::to_string(rate_wpm) + " wpm";
  if (word_gap > 0) s += ", word gap " + std::to_string(word_gap * 10) + " ms";
  if (shift != 1.0) {
    char buf[32];
    std::snprintf(buf, sizeof(buf), ", shift %.3g", shift);
    s += buf;
  }
  return s + ")";
}

std::string Voice::to_json() const {
  JsonObject o;
  o.add("name", name)
      .add("engine", engine_name(engine))
      .add("language", language)
      .add("variant", variant)
      .add("gender", gender == Gender::kMale ? "male" : "female")
      .add("pitch", pitch)
      .add("range", range)
      .add("rate_wpm", rate_wpm)
      .add("word_gap", word_gap)
      .add("shift", shift)
      .add("breathy", breathy)
      .add("split", split_name(split));
  return o.str();
}

Status validate_voice(const Voice& v) {
  auto bad = [&](const std::string& what) {
    return Error(Errc::kInvalidArgument, "voice \"" + v.name + "\": " + what);
  };
  if (v.name.empty()) return bad("no name");
  if (v.language.empty()) return bad("no language");
  if (v.pitch < 0 || v.pitch > 99) return bad("pitch " + std::to_string(v.pitch) + " not in 0..99");
  if (v.range < 0 || v.range > 99) return bad("range " + std::to_string(v.range) + " not in 0..99");
  if (v.rate_wpm < 80 || v.rate_wpm > 450) {
    return bad("rate " + std::to_string(v.rate_wpm) + " wpm not in 80..450");
  }
  if (v.word_gap < 0 || v.word_gap > 20) {
    return bad("word gap " + std::to_string(v.word_gap) + " not in 0..20");
  }
  if (!(v.shift >= 0.85 && v.shift <= 1.20)) {  // NaN fails too
    return bad("shift " + std::to_string(v.shift) + " not in 0.85..1.20");
  }
  const double engine_rate = v.rate_wpm / v.shift;
  if (engine_rate < 80 || engine_rate > 450) {
    return bad("rate " + std::to_string(v.rate_wpm) + " wpm with shift " + std::to_string(v.shift) +
               " asks the engine for " + std::to_string(engine_rate) + " wpm, not in 80..450");
  }
  if (v.engine != Engine::kEspeak) {
    if (v.variant.empty()) return bad(std::string("no ") + engine_name(v.engine) + " speaker");
    if (v.word_gap != 0) return bad("a word gap is espeak-ng's alone");
  }
  for (const std::string* s : {&v.language, &v.variant}) {
    for (char c : *s) {
      const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                      c == '-' || c == '_';
      if (!ok) return bad("language/variant \"" + *s + "\" has a character espeak-ng cannot take");
    }
  }
  return Status::Ok();
}

const std::vector<Voice>& voice_bank() {
  static const std::vector<Voice> bank = build_bank();
  return bank;
}

std::vector<Voice> voices_for_split(Split split) {
  std::vector<Voice> out;
  for (const Voice& v : voice_bank()) {
    if (v.split == split) out.push_back(v);
  }
  return out;
}

Expected<Voice> find_voice(const std::string& name) {
  for (const Voice& v : voice_bank()) {
    if (v.name == name) return v;
  }
  return Error(Errc::kNotFound, "no voice \"" + name + "\" in the talker's voice bank");
}

}  // namespace mt::talker
