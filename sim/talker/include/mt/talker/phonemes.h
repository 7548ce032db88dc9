// The phoneme inventory of the synthetic talker: every symbol espeak-ng 1.51 emits for the
// English voices of the voice bank (en-us, en-gb, en-gb-x-rp, en-gb-scotland, en-029,
// en-us-nyc, en-gb-x-gbclan, en-gb-x-gbcwmd), with the articulatory features that the
// animation code maps to visemes and blendshape weights.
//
// Symbols are espeak-ng's ASCII phoneme mnemonics (docs/phonemes.md of espeak-ng; e.g. "S" is
// /ʃ/, "tS" /tʃ/, "3:" /ɜː/, "t#" the American flap). Every pause espeak-ng reports ("_", "_:",
// "_!", ...) is the one silence symbol "_" in an Utterance (speech.h).
//
// Thread-safe: the table is immutable; the unknown-symbol log is guarded.
#pragma once

#include <span>
#include <string>
#include <vector>

#include "mt/core/error.h"

namespace mt::talker {

enum class Place {
  kNone,          // vowels, silence, /h/ (no constriction of its own)
  kBilabial,      // p b m
  kLabiodental,   // f v
  kDental,        // T D (tongue tip at the teeth), dental t[ d[
  kAlveolar,      // t d n s z l r
  kPostalveolar,  // S Z tS dZ
  kRetroflex,     // s. z. n. l. r.
  kPalatal,       // j, c, C
  kVelar,         // k g N x
  kLabiovelar,    // w (lips rounded and tongue back)
  kUvular,        // q X
  kGlottal,       // h ?
};

enum class Manner {
  kSilence,
  kVowel,      // monophthong
  kDiphthong,  // the target moves from (openness, rounding, spread) to end_*
  kStop,       // plosive: closure, then release
  kAffricate,  // stop released into a fricative
  kNasal,
  kFricative,
  kApproximant,  // j w r, and espeak's palatalisation mark ";"
  kLateral,      // l and its variants
  kTap,          // the flap t# of en-us "water"
  kTrill,
  kSyllabic,  // syllabic consonant: n- m- l- r- @L ("button", "bottle")
};

const char* place_name(Place place);
const char* manner_name(Manner manner);

struct PhonemeInfo {
  std::string symbol;  // espeak-ng mnemonic
  std::string ipa;     // the usual IPA value (UTF-8), for documents and debugging
  Manner manner = Manner::kSilence;
  Place place = Place::kNone;
  bool vowel = false;  // manner is kVowel or kDiphthong
  bool voiced = false;
  bool closure = false;  // lips sealed at some point: p b m m-
  bool silence = false;  // a pause: mouth at rest
  // Mouth targets, 0..1: jaw opening, lip rounding/protrusion, lip spreading. For a diphthong
  // these are the start; end_* the end (equal to the start for everything else).
  float openness = 0.0f;
  float rounding = 0.0f;
  float spread = 0.0f;
  float end_openness = 0.0f;
  float end_rounding = 0.0f;
  float end_spread = 0.0f;
  // A phoneme of General American English that any reasonable en-us corpus must contain (the
  // coverage target of SentenceGenerator; see core_phonemes_en_us()).
  bool core_en_us = false;
};

// The whole table, in a fixed order.
std::span<const PhonemeInfo> phoneme_inventory();

// Features of `symbol`. Pause symbols ("_", "_:", "_!", "_^_", "||", ...) give the silence
// entry. An unknown symbol gives a neutral, slightly open non-vowel entry (symbol "?unknown",
// place kNone) and is logged once per symbol as a warning.
const PhonemeInfo& phoneme_info(const std::string& symbol);

// True when `symbol` is in the table (pauses included); no fallback, no log.
bool is_known_phoneme(const std::string& symbol);

// True for espeak-ng's pause symbols: "_" and anything starting with "_", and "||".
bool is_pause_symbol(const std::string& symbol);

// The Oculus (OVR LipSync) viseme a phoneme shows as, by OVR's reference ("PP" for p b m, "FF"
// f v, "TH", "DD" t d, "kk" k g, "CH" tS dZ S, "SS" s z, "nn" n l, "RR" r, "aa" car, "E" bed,
// "ih" tip, "oh" toe, "ou" book, "sil" silence), decided from the articulatory features; null
// for a phoneme no viseme stands for (schwas and r-coloured vowels, /h/, /j/, glottal stops).
const char* ovr_viseme(const PhonemeInfo& phoneme);

// The CMU / radio phone set (the CMU Pronouncing Dictionary's 39 phones, lower case, plus the
// extra phones of flite's and festival's US English lexicons: ax axr dx el em en nx hv, and
// their pauses pau, sil, h#, brth) mapped onto this inventory, so that visemes, coarticulation
// and bilabial closure work the same for every engine (speech_engine.h). pocketsphinx writes
// the same phones in upper case with SIL; case is ignored.
struct CmuPhone {
  const char* cmu;        // "aa", "ah", ...
  const char* stressed;   // the inventory symbol for a stressed (or stress-free) phone
  const char* unstressed; // for an unstressed vowel (ah0 -> "@", er0 -> "3"); = stressed otherwise
};
std::span<const CmuPhone> cmu_phone_table();
// The inventory symbol of a CMU phone: `stress` 0 unstressed, 1 or 2 stressed (the dictionary's
// digit, or the syllable's stress for flite / festival). Pauses give "_". kNotFound naming the
// phone when it is not in the table.
Expected<std::string> cmu_phone_symbol(const std::string& phone, int stress = 1);

// The core_en_us symbols: 25 consonants (the 24 of English and the flap t#) and 24 vowels,
// diphthongs and r-coloured vowels of General American as espeak-ng's en-us writes them. Rarer
// en-us symbols (U@ o@ aI@ i@3 I# I2 a# @L r- n- ? ; ...) are in the inventory but not required.
std::vector<std::string> core_phonemes_en_us();

}  // namespace mt::talker
