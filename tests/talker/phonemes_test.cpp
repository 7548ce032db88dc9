#include "mt/talker/phonemes.h"

#include <gtest/gtest.h>

#include <set>

namespace mt::talker {
namespace {

TEST(PhonemeInventory, SymbolsAreUnique) {
  std::set<std::string> seen;
  for (const PhonemeInfo& p : phoneme_inventory()) {
    EXPECT_TRUE(seen.insert(p.symbol).second) << p.symbol;
  }
}

TEST(PhonemeInventory, FeaturesAreInRangeAndConsistent) {
  for (const PhonemeInfo& p : phoneme_inventory()) {
    for (float f :
         {p.openness, p.rounding, p.spread, p.end_openness, p.end_rounding, p.end_spread}) {
      EXPECT_GE(f, 0.0f) << p.symbol;
      EXPECT_LE(f, 1.0f) << p.symbol;
    }
    EXPECT_EQ(p.vowel, p.manner == Manner::kVowel || p.manner == Manner::kDiphthong) << p.symbol;
    EXPECT_EQ(p.silence, p.manner == Manner::kSilence) << p.symbol;
    if (p.manner != Manner::kDiphthong) {
      EXPECT_EQ(p.openness, p.end_openness) << p.symbol;
      EXPECT_EQ(p.rounding, p.end_rounding) << p.symbol;
    }
    if (p.closure) {
      EXPECT_EQ(p.place, Place::kBilabial) << p.symbol;
      EXPECT_EQ(p.openness, 0.0f) << p.symbol;
    }
  }
}

TEST(PhonemeInventory, BilabialClosuresArePBM) {
  EXPECT_TRUE(phoneme_info("p").closure);
  EXPECT_TRUE(phoneme_info("b").closure);
  EXPECT_TRUE(phoneme_info("m").closure);
  EXPECT_FALSE(phoneme_info("f").closure);
  EXPECT_EQ(phoneme_info("f").place, Place::kLabiodental);
  EXPECT_EQ(phoneme_info("T").place, Place::kDental);
  EXPECT_EQ(phoneme_info("S").place, Place::kPostalveolar);
  EXPECT_EQ(phoneme_info("k").place, Place::kVelar);
  EXPECT_EQ(phoneme_info("h").place, Place::kGlottal);
  EXPECT_GT(phoneme_info("u:").rounding, 0.8f);
  EXPECT_GT(phoneme_info("A:").openness, phoneme_info("i:").openness);
  EXPECT_GT(phoneme_info("i:").spread, phoneme_info("u:").spread);
}

TEST(PhonemeInventory, PauseSymbolsAreSilence) {
  for (const char* s : {"_", "_:", "_!", "_^_", "||"}) {
    EXPECT_TRUE(is_pause_symbol(s)) << s;
    EXPECT_TRUE(is_known_phoneme(s)) << s;
    EXPECT_TRUE(phoneme_info(s).silence) << s;
  }
  EXPECT_FALSE(is_pause_symbol("p"));
}

TEST(PhonemeInventory, UnknownSymbolGetsNeutralFallback) {
  EXPECT_FALSE(is_known_phoneme("Qx9"));
  const PhonemeInfo& sut = phoneme_info("Qx9");
  EXPECT_EQ(sut.symbol, "?unknown");
  EXPECT_FALSE(sut.silence);
  EXPECT_FALSE(sut.closure);
  EXPECT_EQ(&phoneme_info("Qx9"), &sut);  // second call: same entry, not logged again
}

TEST(PhonemeInventory, CoreEnUsSetHasEveryEnglishConsonant) {
  const auto core = core_phonemes_en_us();
  const std::set<std::string> sut(core.begin(), core.end());
  for (const char* c : {"p", "b", "t", "d",  "k",  "g", "f", "v", "T", "D", "s", "z",
                        "S", "Z", "h", "tS", "dZ", "m", "n", "N", "l", "r", "j", "w"}) {
    EXPECT_TRUE(sut.count(c)) << c;
  }
  for (const char* v :
       {"i:", "I", "E", "a", "A:", "O:", "U", "u:", "V", "@", "3:", "eI", "aI", "OI", "aU", "oU"}) {
    EXPECT_TRUE(sut.count(v)) << v;
  }
}

}  // namespace
}  // namespace mt::talker
