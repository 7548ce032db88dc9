#include "mt/talker/phonemes.h"

#include <mutex>
#include <set>
#include <unordered_map>

#include "mt/core/log.h"

namespace mt::talker {
namespace {

// Mouth targets are rough visual judgements (jaw opening, lip rounding and spreading) from
// the standard articulatory descriptions of each sound (e.g. Ladefoged & Johnson, "A Course in
// Phonetics", ch. 1-4); the animation code scales them.
PhonemeInfo vowel(const char* sym, const char* ipa, float open, float round, float spread,
                  bool core = false) {
  PhonemeInfo p;
  p.symbol = sym;
  p.ipa = ipa;
  p.manner = Manner::kVowel;
  p.vowel = true;
  p.voiced = true;
  p.openness = p.end_openness = open;
  p.rounding = p.end_rounding = round;
  p.spread = p.end_spread = spread;
  p.core_en_us = core;
  return p;
}

PhonemeInfo diph(const char* sym, const char* ipa, float o1, float r1, float s1, float o2, float r2,
                 float s2, bool core = false) {
  PhonemeInfo p = vowel(sym, ipa, o1, r1, s1, core);
  p.manner = Manner::kDiphthong;
  p.end_openness = o2;
  p.end_rounding = r2;
  p.end_spread = s2;
  return p;
}

PhonemeInfo cons(const char* sym, const char* ipa, Manner manner, Place place, bool voiced,
                 float open, float round, float spread, bool core = false) {
  PhonemeInfo p;
  p.symbol = sym;
  p.ipa = ipa;
  p.manner = manner;
  p.place = place;
  p.voiced = voiced;
  p.closure = place == Place::kBilabial &&
              (manner == Manner::kStop || manner == Manner::kNasal || manner == Manner::kSyllabic);
  p.openness = p.end_openness = open;
  p.rounding = p.end_rounding = round;
  p.spread = p.end_spread = spread;
  p.core_en_us = core;
  return p;
}

PhonemeInfo silence_entry(const char* sym) {
  PhonemeInfo p;
  p.symbol = sym;
  p.manner = Manner::kSilence;
  p.silence = true;
  return p;
}

using M = Manner;
using P = Place;

std::vector<PhonemeInfo> build_table() {
  std::vector<PhonemeInfo> t;
  t.push_back(silence_entry("_"));
  // Vowels. Symbols from espeak-ng's phoneme tables "en", "en-us", "en-rp", "en-sc", "en-n",
  // "en-wm", "en-wi", "en-us-nyc" and the base vowels they inherit.
  t.push_back(vowel("@", "ə", 0.35f, 0.10f, 0.20f, true));
  t.push_back(vowel("@2", "ə", 0.35f, 0.10f, 0.20f));
  t.push_back(vowel("@5", "ə", 0.35f, 0.15f, 0.15f));
  t.push_back(vowel("@-", "ə", 0.30f, 0.10f, 0.20f));
  t.push_back(vowel("@#", "ə", 0.35f, 0.10f, 0.20f));
  t.push_back(vowel("3", "ɚ", 0.35f, 0.30f, 0.10f, true));
  t.push_back(vowel("3:", "ɜː", 0.40f, 0.25f, 0.15f, true));
  t.push_back(vowel("a", "æ", 0.70f, 0.00f, 0.40f, true));
  t.push_back(vowel("a#", "ɐ", 0.45f, 0.00f, 0.20f));
  t.push_back(vowel("a2", "ɐ", 0.45f, 0.00f, 0.20f));
  t.push_back(vowel("a#2", "ɐ", 0.45f, 0.00f, 0.20f));
  t.push_back(vowel("a/", "a", 0.70f, 0.00f, 0.30f));
  t.push_back(vowel("aa", "æ", 0.75f, 0.00f, 0.30f, true));
  t.push_back(vowel("A:", "ɑː", 0.85f, 0.00f, 0.10f, true));
  t.push_back(vowel("A#", "ɑ", 0.80f, 0.00f, 0.10f));
  t.push_back(vowel("A~", "ɑ̃", 0.75f, 0.10f, 0.05f));
  t.push_back(vowel("E", "ɛ", 0.55f, 0.00f, 0.40f, true));
  t.push_back(vowel("E#", "ɛ", 0.55f, 0.00f, 0.40f));
  t.push_back(vowel("E2", "ɛ", 0.55f, 0.00f, 0.40f));
  t.push_back(vowel("e", "e", 0.40f, 0.00f, 0.50f));
  t.push_back(vowel("e:", "eː", 0.40f, 0.00f, 0.50f));
  t.push_back(vowel("e#", "ɛ", 0.50f, 0.00f, 0.40f));
  t.push_back(vowel("I", "ɪ", 0.25f, 0.00f, 0.55f, true));
  t.push_back(vowel("I#", "ɨ", 0.25f, 0.00f, 0.45f));
  t.push_back(vowel("I2", "ɪ", 0.25f, 0.00f, 0.50f));
  t.push_back(vowel("I2#", "ɨ", 0.25f, 0.00f, 0.45f));
  t.push_back(vowel("i", "i", 0.18f, 0.00f, 0.65f, true));
  t.push_back(vowel("i:", "iː", 0.15f, 0.00f, 0.75f, true));
  t.push_back(vowel("0", "ɒ", 0.75f, 0.35f, 0.00f, true));
  t.push_back(vowel("0#", "ɒ", 0.75f, 0.35f, 0.00f));
  t.push_back(vowel("02", "ɒ", 0.75f, 0.35f, 0.00f));
  t.push_back(vowel("O", "ɔ", 0.60f, 0.60f, 0.00f));
  t.push_back(vowel("O:", "ɔː", 0.60f, 0.65f, 0.00f, true));
  t.push_back(vowel("O2", "ɔ", 0.60f, 0.55f, 0.00f));
  t.push_back(vowel("O~", "ɔ̃", 0.55f, 0.60f, 0.00f));
  t.push_back(vowel("o", "o", 0.40f, 0.70f, 0.00f));
  t.push_back(vowel("o:", "oː", 0.40f, 0.70f, 0.00f));
  t.push_back(vowel("U", "ʊ", 0.25f, 0.60f, 0.00f, true));
  t.push_back(vowel("u", "u", 0.20f, 0.85f, 0.00f));
  t.push_back(vowel("u:", "uː", 0.20f, 0.90f, 0.00f, true));
  t.push_back(vowel("V", "ʌ", 0.55f, 0.00f, 0.15f, true));
  t.push_back(vowel("y", "y", 0.20f, 0.85f, 0.00f));
  t.push_back(vowel("Y", "ʏ", 0.25f, 0.70f, 0.00f));
  t.push_back(vowel("#@", "ə", 0.35f, 0.10f, 0.20f));
  t.push_back(vowel("#a", "a", 0.60f, 0.00f, 0.30f));
  t.push_back(vowel("#e", "e", 0.40f, 0.00f, 0.50f));
  t.push_back(vowel("#i", "i", 0.18f, 0.00f, 0.65f));
  t.push_back(vowel("#o", "o", 0.40f, 0.70f, 0.00f));
  t.push_back(vowel("#u", "u", 0.20f, 0.85f, 0.00f));
  // Diphthongs and r-coloured vowels (start → end).
  t.push_back(diph("aI", "aɪ", 0.75f, 0.00f, 0.30f, 0.25f, 0.00f, 0.55f, true));
  t.push_back(diph("aI2", "aɪ", 0.70f, 0.00f, 0.30f, 0.25f, 0.00f, 0.55f));
  t.push_back(diph("aI@", "aɪə", 0.75f, 0.00f, 0.30f, 0.35f, 0.10f, 0.20f));
  t.push_back(diph("aI3", "aɪɚ", 0.75f, 0.00f, 0.30f, 0.35f, 0.30f, 0.10f));
  t.push_back(diph("aU", "aʊ", 0.75f, 0.00f, 0.30f, 0.25f, 0.70f, 0.00f, true));
  t.push_back(diph("aU@", "aʊə", 0.75f, 0.00f, 0.30f, 0.35f, 0.30f, 0.10f));
  t.push_back(diph("eI", "eɪ", 0.40f, 0.00f, 0.50f, 0.25f, 0.00f, 0.55f, true));
  t.push_back(diph("EI", "ɛɪ", 0.50f, 0.00f, 0.45f, 0.25f, 0.00f, 0.55f));
  t.push_back(diph("eU", "eʊ", 0.40f, 0.00f, 0.40f, 0.25f, 0.70f, 0.00f));
  t.push_back(diph("iU", "iʊ", 0.18f, 0.00f, 0.60f, 0.25f, 0.70f, 0.00f));
  t.push_back(diph("OI", "ɔɪ", 0.55f, 0.60f, 0.00f, 0.25f, 0.00f, 0.50f, true));
  t.push_back(diph("oI", "oɪ", 0.45f, 0.65f, 0.00f, 0.25f, 0.00f, 0.50f));
  t.push_back(diph("uI", "uɪ", 0.20f, 0.85f, 0.00f, 0.25f, 0.00f, 0.50f));
  t.push_back(diph("oU", "oʊ", 0.45f, 0.60f, 0.00f, 0.25f, 0.80f, 0.00f, true));
  t.push_back(diph("oU#", "əʊ", 0.40f, 0.30f, 0.00f, 0.25f, 0.75f, 0.00f));
  t.push_back(diph("A@", "ɑɹ", 0.80f, 0.00f, 0.10f, 0.35f, 0.35f, 0.05f, true));
  t.push_back(diph("O@", "ɔɹ", 0.60f, 0.60f, 0.00f, 0.35f, 0.40f, 0.00f, true));
  t.push_back(diph("o@", "oɹ", 0.45f, 0.70f, 0.00f, 0.35f, 0.40f, 0.00f));
  t.push_back(diph("e@", "ɛɹ", 0.50f, 0.00f, 0.40f, 0.35f, 0.25f, 0.10f, true));
  t.push_back(diph("i@", "ɪɹ", 0.20f, 0.00f, 0.60f, 0.35f, 0.25f, 0.10f, true));
  t.push_back(diph("i@3", "ɪɚ", 0.20f, 0.00f, 0.60f, 0.35f, 0.30f, 0.10f));
  t.push_back(diph("U@", "ʊɹ", 0.25f, 0.65f, 0.00f, 0.35f, 0.30f, 0.10f));
  t.push_back(diph("IR", "ɪɹ", 0.25f, 0.00f, 0.50f, 0.30f, 0.30f, 0.10f));
  t.push_back(diph("VR", "ʌɹ", 0.55f, 0.00f, 0.15f, 0.30f, 0.30f, 0.10f));
  // Stops.
  t.push_back(cons("p", "p", M::kStop, P::kBilabial, false, 0.00f, 0.10f, 0.00f, true));
  t.push_back(cons("b", "b", M::kStop, P::kBilabial, true, 0.00f, 0.10f, 0.00f, true));
  t.push_back(cons("t", "t", M::kStop, P::kAlveolar, false, 0.20f, 0.00f, 0.30f, true));
  t.push_back(cons("t2", "t", M::kStop, P::kAlveolar, false, 0.20f, 0.00f, 0.30f));
  t.push_back(cons("t[", "t̪", M::kStop, P::kDental, false, 0.20f, 0.00f, 0.30f));
  t.push_back(cons("d", "d", M::kStop, P::kAlveolar, true, 0.20f, 0.00f, 0.30f, true));
  t.push_back(cons("d#", "d", M::kStop, P::kAlveolar, true, 0.20f, 0.00f, 0.30f));
  t.push_back(cons("d[", "d̪", M::kStop, P::kDental, true, 0.20f, 0.00f, 0.30f));
  t.push_back(cons("k", "k", M::kStop, P::kVelar, false, 0.25f, 0.00f, 0.20f, true));
  t.push_back(cons("g", "ɡ", M::kStop, P::kVelar, true, 0.25f, 0.00f, 0.20f, true));
  t.push_back(cons("c", "c", M::kStop, P::kPalatal, false, 0.20f, 0.00f, 0.40f));
  t.push_back(cons("J", "ɟ", M::kStop, P::kPalatal, true, 0.20f, 0.00f, 0.40f));
  t.push_back(cons("q", "q", M::kStop, P::kUvular, false, 0.30f, 0.00f, 0.10f));
  t.push_back(cons("?", "ʔ", M::kStop, P::kGlottal, false, 0.25f, 0.00f, 0.20f));
  t.push_back(cons("t#", "ɾ", M::kTap, P::kAlveolar, true, 0.25f, 0.00f, 0.30f, true));
  // Affricates.
  t.push_back(cons("tS", "tʃ", M::kAffricate, P::kPostalveolar, false, 0.15f, 0.55f, 0.00f, true));
  t.push_back(cons("dZ", "dʒ", M::kAffricate, P::kPostalveolar, true, 0.15f, 0.55f, 0.00f, true));
  t.push_back(cons("tS;", "tʃʲ", M::kAffricate, P::kPostalveolar, false, 0.15f, 0.45f, 0.10f));
  t.push_back(cons("dZ;", "dʒʲ", M::kAffricate, P::kPostalveolar, true, 0.15f, 0.45f, 0.10f));
  t.push_back(cons("ts", "ts", M::kAffricate, P::kAlveolar, false, 0.10f, 0.00f, 0.45f));
  // Nasals.
  t.push_back(cons("m", "m", M::kNasal, P::kBilabial, true, 0.00f, 0.05f, 0.00f, true));
  t.push_back(cons("n", "n", M::kNasal, P::kAlveolar, true, 0.20f, 0.00f, 0.25f, true));
  t.push_back(cons("N", "ŋ", M::kNasal, P::kVelar, true, 0.25f, 0.00f, 0.20f, true));
  t.push_back(cons("n.", "ɳ", M::kNasal, P::kRetroflex, true, 0.20f, 0.00f, 0.20f));
  t.push_back(cons("n^", "ɲ", M::kNasal, P::kPalatal, true, 0.20f, 0.00f, 0.35f));
  t.push_back(cons("J^", "ɲ", M::kNasal, P::kPalatal, true, 0.20f, 0.00f, 0.35f));
  t.push_back(cons("m-", "m̩", M::kSyllabic, P::kBilabial, true, 0.00f, 0.05f, 0.00f));
  t.push_back(cons("n-", "n̩", M::kSyllabic, P::kAlveolar, true, 0.20f, 0.00f, 0.25f));
  t.push_back(cons("N-", "ŋ̍", M::kSyllabic, P::kVelar, true, 0.25f, 0.00f, 0.20f));
  t.push_back(cons("@L", "əl", M::kSyllabic, P::kAlveolar, true, 0.30f, 0.05f, 0.20f));
  t.push_back(cons("l-", "l̩", M::kSyllabic, P::kAlveolar, true, 0.25f, 0.05f, 0.20f));
  t.push_back(cons("r-", "ɚ", M::kSyllabic, P::kAlveolar, true, 0.25f, 0.35f, 0.05f));
  // Fricatives.
  t.push_back(cons("f", "f", M::kFricative, P::kLabiodental, false, 0.10f, 0.00f, 0.20f, true));
  t.push_back(cons("v", "v", M::kFricative, P::kLabiodental, true, 0.10f, 0.00f, 0.20f, true));
  t.push_back(cons("v#", "ʋ", M::kApproximant, P::kLabiodental, true, 0.12f, 0.00f, 0.20f));
  t.push_back(cons("B", "β", M::kFricative, P::kBilabial, true, 0.05f, 0.10f, 0.00f));
  t.push_back(cons("T", "θ", M::kFricative, P::kDental, false, 0.15f, 0.00f, 0.30f, true));
  t.push_back(cons("D", "ð", M::kFricative, P::kDental, true, 0.15f, 0.00f, 0.30f, true));
  t.push_back(cons("s", "s", M::kFricative, P::kAlveolar, false, 0.08f, 0.00f, 0.50f, true));
  t.push_back(cons("z", "z", M::kFricative, P::kAlveolar, true, 0.08f, 0.00f, 0.50f, true));
  t.push_back(cons("z#", "z", M::kFricative, P::kAlveolar, true, 0.08f, 0.00f, 0.50f));
  t.push_back(cons("z/2", "z", M::kFricative, P::kAlveolar, true, 0.08f, 0.00f, 0.50f));
  t.push_back(cons("s;", "sʲ", M::kFricative, P::kAlveolar, false, 0.08f, 0.00f, 0.55f));
  t.push_back(cons("z;", "zʲ", M::kFricative, P::kAlveolar, true, 0.08f, 0.00f, 0.55f));
  t.push_back(cons("s.", "ʂ", M::kFricative, P::kRetroflex, false, 0.10f, 0.20f, 0.20f));
  t.push_back(cons("z.", "ʐ", M::kFricative, P::kRetroflex, true, 0.10f, 0.20f, 0.20f));
  t.push_back(cons("S", "ʃ", M::kFricative, P::kPostalveolar, false, 0.12f, 0.60f, 0.00f, true));
  t.push_back(cons("Z", "ʒ", M::kFricative, P::kPostalveolar, true, 0.12f, 0.60f, 0.00f, true));
  t.push_back(cons("S;", "ɕ", M::kFricative, P::kPostalveolar, false, 0.12f, 0.40f, 0.20f));
  t.push_back(cons("Z;", "ʑ", M::kFricative, P::kPostalveolar, true, 0.12f, 0.40f, 0.20f));
  t.push_back(cons("C", "ç", M::kFricative, P::kPalatal, false, 0.18f, 0.00f, 0.45f));
  t.push_back(cons("x", "x", M::kFricative, P::kVelar, false, 0.25f, 0.05f, 0.15f));
  t.push_back(cons("X", "χ", M::kFricative, P::kUvular, false, 0.30f, 0.05f, 0.10f));
  t.push_back(cons("h", "h", M::kFricative, P::kGlottal, false, 0.40f, 0.00f, 0.20f, true));
  // Approximants, laterals, rhotics.
  t.push_back(cons("j", "j", M::kApproximant, P::kPalatal, true, 0.15f, 0.00f, 0.60f, true));
  t.push_back(cons(";", "ʲ", M::kApproximant, P::kPalatal, true, 0.18f, 0.00f, 0.50f));
  t.push_back(cons("w", "w", M::kApproximant, P::kLabiovelar, true, 0.12f, 0.90f, 0.00f, true));
  t.push_back(cons("w#", "ʍ", M::kApproximant, P::kLabiovelar, false, 0.12f, 0.90f, 0.00f));
  t.push_back(cons("w2", "w", M::kApproximant, P::kLabiovelar, true, 0.12f, 0.85f, 0.00f));
  t.push_back(cons("r", "ɹ", M::kApproximant, P::kAlveolar, true, 0.20f, 0.40f, 0.00f, true));
  t.push_back(cons("r/", "ɹ", M::kApproximant, P::kAlveolar, true, 0.20f, 0.40f, 0.00f));
  t.push_back(cons("r.", "ɻ", M::kApproximant, P::kRetroflex, true, 0.20f, 0.35f, 0.00f));
  t.push_back(cons("r\"", "ɹ", M::kApproximant, P::kAlveolar, true, 0.20f, 0.40f, 0.00f));
  t.push_back(cons("R", "r", M::kTrill, P::kAlveolar, true, 0.22f, 0.10f, 0.10f));
  t.push_back(cons("R2", "r", M::kTrill, P::kAlveolar, true, 0.22f, 0.10f, 0.10f));
  t.push_back(cons("R3", "ʀ", M::kTrill, P::kUvular, true, 0.25f, 0.05f, 0.10f));
  t.push_back(cons("l", "l", M::kLateral, P::kAlveolar, true, 0.25f, 0.00f, 0.25f, true));
  t.push_back(cons("l#", "ɫ", M::kLateral, P::kAlveolar, true, 0.25f, 0.10f, 0.15f));
  t.push_back(cons("l/", "ɫ", M::kLateral, P::kAlveolar, true, 0.25f, 0.10f, 0.15f));
  t.push_back(cons("l/2", "ɫ", M::kLateral, P::kAlveolar, true, 0.25f, 0.10f, 0.15f));
  t.push_back(cons("l/3", "l", M::kLateral, P::kAlveolar, true, 0.25f, 0.00f, 0.25f));
  t.push_back(cons("L/", "ɫ", M::kLateral, P::kAlveolar, true, 0.25f, 0.10f, 0.15f));
  t.push_back(cons("l^", "ʎ", M::kLateral, P::kPalatal, true, 0.20f, 0.00f, 0.35f));
  t.push_back(cons("l.", "ɭ", M::kLateral, P::kRetroflex, true, 0.22f, 0.00f, 0.20f));
  t.push_back(cons("L", "ʎ", M::kLateral, P::kPalatal, true, 0.20f, 0.00f, 0.35f));
  return t;
}

const std::vector<PhonemeInfo>& table() {
  static const std::vector<PhonemeInfo> t = build_table();
  return t;
}

const std::unordered_map<std::string, const PhonemeInfo*>& index() {
  static const auto idx = [] {
    std::unordered_map<std::string, const PhonemeInfo*> m;
    for (const PhonemeInfo& p : table()) m.emplace(p.symbol, &p);
    return m;
  }();
  return idx;
}

const PhonemeInfo& unknown_entry() {
  static const PhonemeInfo p = [] {
    PhonemeInfo u = cons("?unknown", "", M::kApproximant, P::kNone, true, 0.25f, 0.0f, 0.2f);
    return u;
  }();
  return p;
}

}  // namespace

const char* ovr_viseme(const PhonemeInfo& p) {
  if (p.silence) return "sil";
  if (p.vowel) {
    if (p.rounding >= 0.5f) return p.openness >= 0.35f ? "oh" : "ou";
    if (p.openness >= 0.6f || (p.openness >= 0.45f && p.spread < 0.3f)) return "aa";
    if (p.spread >= 0.5f && p.openness < 0.3f) return "ih";
    if (p.openness >= 0.38f && p.spread >= 0.35f) return "E";
    return nullptr;
  }
  if (p.closure || p.place == Place::kBilabial) return "PP";
  switch (p.place) {
    case Place::kLabiodental:
      return "FF";
    case Place::kDental:
      return "TH";
    case Place::kPostalveolar:
      return "CH";
    case Place::kVelar:
    case Place::kUvular:
      return "kk";
    case Place::kLabiovelar:
      return "ou";
    case Place::kRetroflex:
      return "RR";
    case Place::kAlveolar:
      if (p.manner == Manner::kAffricate) return "CH";
      if (p.manner == Manner::kFricative) return "SS";
      if (p.manner == Manner::kNasal || p.manner == Manner::kLateral) return "nn";
      if (p.manner == Manner::kApproximant || p.manner == Manner::kTrill) return "RR";
      return "DD";  // stops, the tap
    default:
      return nullptr;
  }
}

const char* place_name(Place place) {
  switch (place) {
    case Place::kNone:
      return "none";
    case Place::kBilabial:
      return "bilabial";
    case Place::kLabiodental:
      return "labiodental";
    case Place::kDental:
      return "dental";
    case Place::kAlveolar:
      return "alveolar";
    case Place::kPostalveolar:
      return "postalveolar";
    case Place::kRetroflex:
      return "retroflex";
    case Place::kPalatal:
      return "palatal";
    case Place::kVelar:
      return "velar";
    case Place::kLabiovelar:
      return "labiovelar";
    case Place::kUvular:
      return "uvular";
    case Place::kGlottal:
      return "glottal";
  }
  return "?";
}

const char* manner_name(Manner manner) {
  switch (manner) {
    case Manner::kSilence:
      return "silence";
    case Manner::kVowel:
      return "vowel";
    case Manner::kDiphthong:
      return "diphthong";
    case Manner::kStop:
      return "stop";
    case Manner::kAffricate:
      return "affricate";
    case Manner::kNasal:
      return "nasal";
    case Manner::kFricative:
      return "fricative";
    case Manner::kApproximant:
      return "approximant";
    case Manner::kLateral:
      return "lateral";
    case Manner::kTap:
      return "tap";
    case Manner::kTrill:
      return "trill";
    case Manner::kSyllabic:
      return "syllabic";
  }
  return "?";
}

std::span<const PhonemeInfo> phoneme_inventory() { return table(); }

bool is_pause_symbol(const std::string& symbol) {
  return (!symbol.empty() && symbol[0] == '_') || symbol == "||";
}

bool is_known_phoneme(const std::string& symbol) {
  return is_pause_symbol(symbol) || index().count(symbol) != 0;
}

const PhonemeInfo& phoneme_info(const std::string& symbol) {
  if (is_pause_symbol(symbol)) return table().front();
  const auto& idx = index();
  if (auto it = idx.find(symbol); it != idx.end()) return *it->second;
  static std::mutex mu;
  static std::set<std::string> logged;
  {
    std::lock_guard<std::mutex> lock(mu);
    if (logged.insert(symbol).second) {
      MT_LOG(kWarn) << "talker: phoneme \"" << symbol
                    << "\" is not in the inventory; using a neutral mouth shape";
    }
  }
  return unknown_entry();
}

std::vector<std::string> core_phonemes_en_us() {
  std::vector<std::string> out;
  for (const PhonemeInfo& p : table()) {
    if (p.core_en_us) out.push_back(p.symbol);
  }
  return out;
}

std::span<const CmuPhone> cmu_phone_table() {
  // General American values (the CMU dictionary's own documentation gives each phone's IPA);
  // espeak-ng's en-us writes the same sounds with these mnemonics.
  static const CmuPhone table[] = {
      {"aa", "A:", "A:"},  {"ae", "a", "a"},    {"ah", "V", "@"},   {"ao", "O:", "O:"},
      {"aw", "aU", "aU"},  {"ax", "@", "@"},    {"axr", "3", "3"},  {"ay", "aI", "aI"},
      {"b", "b", "b"},     {"ch", "tS", "tS"},  {"d", "d", "d"},    {"dh", "D", "D"},
      {"dx", "t#", "t#"},  {"eh", "E", "E"},    {"el", "@L", "@L"}, {"em", "m-", "m-"},
      {"en", "n-", "n-"},  {"er", "3:", "3"},   {"ey", "eI", "eI"}, {"f", "f", "f"},
      {"g", "g", "g"},     {"hh", "h", "h"},    {"hv", "h", "h"},   {"ih", "I", "I"},
      {"iy", "i:", "i"},   {"jh", "dZ", "dZ"},  {"k", "k", "k"},    {"l", "l", "l"},
      {"m", "m", "m"},     {"n", "n", "n"},     {"ng", "N", "N"},   {"nx", "N", "N"},
      {"ow", "oU", "oU"},  {"oy", "OI", "OI"},  {"p", "p", "p"},    {"r", "r", "r"},
      {"s", "s", "s"},     {"sh", "S", "S"},    {"t", "t", "t"},    {"th", "T", "T"},
      {"uh", "U", "U"},    {"uw", "u:", "u:"},  {"v", "v", "v"},    {"w", "w", "w"},
      {"y", "j", "j"},     {"z", "z", "z"},     {"zh", "Z", "Z"},   {"pau", "_", "_"},
      {"sil", "_", "_"},   {"h#", "_", "_"},    {"brth", "_", "_"},
  };
  return table;
}

Expected<std::string> cmu_phone_symbol(const std::string& phone, int stress) {
  std::string lower = phone;
  for (char& c : lower) c = static_cast<char>(c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c);
  for (const CmuPhone& p : cmu_phone_table()) {
    if (lower == p.cmu) return std::string(stress > 0 ? p.stressed : p.unstressed);
  }
  return Error(Errc::kNotFound, "phone \"" + phone + "\" is not in the CMU phone set");
}

}  // namespace mt::talker
