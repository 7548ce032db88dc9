#include "mt/talker/voices.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <set>
#include <tuple>

namespace mt::talker {
namespace {

TEST(VoiceBank, HasAtLeast16ValidVoicesWithUniqueNames) {
  const auto& sut = voice_bank();
  ASSERT_GE(sut.size(), 16u);
  std::set<std::string> names;
  for (const Voice& v : sut) {
    EXPECT_TRUE(validate_voice(v).ok()) << v.describe();
    EXPECT_TRUE(names.insert(v.name).second) << v.name;
  }
}

TEST(VoiceBank, CoversGendersAccentsAndBreathiness) {
  std::set<std::string> languages;
  int male = 0, female = 0, breathy = 0, klatt = 0;
  for (const Voice& v : voice_bank()) {
    languages.insert(v.language);
    (v.gender == Gender::kMale ? male : female)++;
    breathy += v.breathy ? 1 : 0;
    klatt += v.variant.rfind("klatt", 0) == 0 ? 1 : 0;
  }
  EXPECT_GE(languages.size(), 8u);
  EXPECT_GE(male, 6);
  EXPECT_GE(female, 6);
  EXPECT_GE(breathy, 2);
  EXPECT_GE(klatt, 2);
}

TEST(VoiceBank, SettingsArePairwiseDifferent) {
  std::set<std::tuple<Engine, std::string, std::string, int, int, int, int, double>> settings;
  for (const Voice& v : voice_bank()) {
    EXPECT_TRUE(settings
                    .emplace(v.engine, v.language, v.variant, v.pitch, v.range, v.rate_wpm,
                             v.word_gap, v.shift)
                    .second)
        << v.describe();
  }
}

TEST(VoiceBank, TestSplitUsesSpeakersUnseenInTraining) {
  std::set<std::string> seen;  // speakers of train and val, across engines
  for (const Voice& v : voice_bank()) {
    if (v.split != Split::kTest) seen.insert(v.speaker());
  }
  const auto sut = voices_for_split(Split::kTest);
  ASSERT_GE(sut.size(), 3u);
  for (const Voice& v : sut) EXPECT_FALSE(seen.count(v.speaker())) << v.describe();
}

TEST(VoiceBank, EveryEngineSpeaksInTrainingAndHasUnseenTestSpeakers) {
  for (Engine e : {Engine::kEspeak, Engine::kFlite, Engine::kFestival}) {
    int train = 0, test = 0;
    for (const Voice& v : voice_bank()) {
      if (v.engine != e) continue;
      train += v.split == Split::kTrain ? 1 : 0;
      test += v.split == Split::kTest ? 1 : 0;
    }
    EXPECT_GE(train, 2) << engine_name(e);
    EXPECT_GE(test, 1) << engine_name(e);
  }
  // The hold-out: flite's rms and slt (and festival's slt, the same speaker) are heard
  // in the test split only.
  std::set<std::string> test_speakers;
  for (const Voice& v : voices_for_split(Split::kTest)) test_speakers.insert(v.speaker());
  EXPECT_TRUE(test_speakers.count("rms"));
  EXPECT_TRUE(test_speakers.count("slt"));
}

TEST(VoiceBank, ValSplitCombinationsAreNotInTraining) {
  std::set<std::tuple<std::string, std::string>> train;
  std::set<std::tuple<std::string, int, int, double>> train_recorded;
  for (const Voice& v : voices_for_split(Split::kTrain)) {
    train.emplace(v.language, v.variant);
    train_recorded.emplace(v.variant, v.pitch, v.rate_wpm, v.shift);
  }
  const auto sut = voices_for_split(Split::kVal);
  ASSERT_GE(sut.size(), 2u);
  for (const Voice& v : sut) {
    if (v.engine == Engine::kEspeak) {
      EXPECT_FALSE(train.count({v.language, v.variant})) << v.describe();
    } else {  // a recorded speaker has one accent: its pitch, rate and shift differ instead
      EXPECT_FALSE(train_recorded.count({v.variant, v.pitch, v.rate_wpm, v.shift})) << v.describe();
    }
  }
}

TEST(Voice, RecordedSpeakersAreTheSamePersonAcrossEngines) {
  Voice a, b;
  a.engine = Engine::kFlite;
  a.variant = "kal16";
  b.engine = Engine::kFestival;
  b.variant = "kal_diphone";
  EXPECT_EQ(a.speaker(), b.speaker());
  a.variant = "slt";
  b.variant = "cmu_us_slt_arctic_hts";
  EXPECT_EQ(a.speaker(), b.speaker());
  b.variant = "ked_diphone";
  EXPECT_NE(a.speaker(), b.speaker());
}

TEST(Voice, ValidateChecksTheShiftAndTheEnginesRate) {
  Voice v = *find_voice("fl-awb");
  EXPECT_TRUE(validate_voice(v).ok());
  v.shift = 1.3;
  EXPECT_FALSE(validate_voice(v).ok());
  v.shift = std::nan("");
  EXPECT_FALSE(validate_voice(v).ok());
  v.shift = 0.85;
  v.rate_wpm = 440;  // the engine would be asked for 518 wpm
  EXPECT_FALSE(validate_voice(v).ok());
  v = *find_voice("fl-awb");
  v.word_gap = 2;
  EXPECT_FALSE(validate_voice(v).ok());
  v = *find_voice("fl-awb");
  v.variant = "";
  EXPECT_FALSE(validate_voice(v).ok());
}

TEST(Voice, JsonNamesTheEngineAndShift) {
  const std::string sut = find_voice("fe-ked-up")->to_json();
  EXPECT_NE(sut.find("\"engine\":\"festival\""), std::string::npos) << sut;
  EXPECT_NE(sut.find("\"shift\":1.18"), std::string::npos) << sut;
}

TEST(VoiceBank, SplitsPartitionTheBank) {
  const std::size_t n = voices_for_split(Split::kTrain).size() +
                        voices_for_split(Split::kVal).size() +
                        voices_for_split(Split::kTest).size();
  EXPECT_EQ(n, voice_bank().size());
  EXPECT_GE(voices_for_split(Split::kTrain).size(), 12u);
}

TEST(Voice, EspeakNameUsesEspeakFileNames) {
  Voice v;
  v.language = "en-gb";
  v.variant = "f2";
  EXPECT_EQ(v.espeak_name(), "en+f2");
  v.language = "en-us";
  v.variant = "";
  EXPECT_EQ(v.espeak_name(), "en-us");
}

TEST(Voice, ValidateRejectsOutOfRangeSettings) {
  Voice v = voice_bank().front();
  v.pitch = 120;
  const Status sut = validate_voice(v);
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.code(), Errc::kInvalidArgument);
  EXPECT_NE(sut.error().message().find(v.name), std::string::npos);
  v = voice_bank().front();
  v.variant = "m1 --evil";
  EXPECT_FALSE(validate_voice(v).ok());
}

TEST(Voice, FindVoiceByName) {
  ASSERT_TRUE(find_voice("us-m1").ok());
  const auto sut = find_voice("nobody");
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
}

TEST(TrainingVariants, AreUniqueValidNamesAndNoneIsATestVoicesOrWhispering) {
  std::set<std::string> test_variants;
  for (const Voice& v : voices_for_split(Split::kTest)) test_variants.insert(v.variant);
  std::set<std::string> names;
  int female = 0;
  for (const Variant& sut : training_variants()) {
    EXPECT_TRUE(names.insert(sut.name).second) << sut.name;
    EXPECT_FALSE(test_variants.count(sut.name)) << sut.name;
    EXPECT_EQ(std::string(sut.name).find("whisper"), std::string::npos) << sut.name;
    Voice v = voice_bank().front();
    v.variant = sut.name;
    EXPECT_TRUE(validate_voice(v).ok()) << sut.name;
    female += sut.gender == Gender::kFemale ? 1 : 0;
  }
  EXPECT_GE(names.size(), 60u);
  EXPECT_GE(female, 12);
}

TEST(PersonalVoice, IsValidDeterministicAndKeepsAccentGenderAndWordGap) {
  for (const Voice& base : voices_for_split(Split::kTrain)) {
    for (uint64_t seed = 0; seed < 50; ++seed) {
      const Voice sut = personal_voice(base, seed);
      EXPECT_TRUE(validate_voice(sut).ok()) << sut.describe();
      EXPECT_EQ(sut.language, base.language);
      EXPECT_EQ(sut.gender, base.gender) << sut.describe();
      EXPECT_EQ(sut.word_gap, base.word_gap);
      EXPECT_EQ(sut.split, Split::kTrain);
      EXPECT_EQ(sut.engine, base.engine);
      if (base.engine == Engine::kEspeak) {
        EXPECT_EQ(sut.name, base.name + "~" + sut.variant);
        EXPECT_EQ(sut.shift, base.shift);
      } else {  // a recorded speaker keeps its speaker and moves its shift
        EXPECT_EQ(sut.variant, base.variant);
        EXPECT_LE(std::abs(sut.shift - base.shift), 0.08 * base.shift + 0.005) << sut.describe();
        EXPECT_EQ(sut.name.rfind(base.name + "~p", 0), 0u) << sut.name;
      }
      EXPECT_LE(std::abs(sut.pitch - base.pitch), 12) << sut.describe();
      EXPECT_LE(std::abs(sut.range - base.range), 15) << sut.describe();
      EXPECT_LE(std::abs(sut.rate_wpm - base.rate_wpm), base.rate_wpm * 15 / 100) << sut.describe();
      EXPECT_EQ(sut.describe(), personal_voice(base, seed).describe());
      if (base.breathy) {
        EXPECT_EQ(sut.variant, base.variant);
      }
    }
  }
}

TEST(PersonalVoice, IsNeverAValOrTestVoiceAndNeverUsesATestVariant) {
  std::set<std::string> test_variants;
  for (const Voice& v : voices_for_split(Split::kTest)) test_variants.insert(v.variant);
  for (const Voice& base : voices_for_split(Split::kTrain)) {
    for (uint64_t seed = 0; seed < 2000; ++seed) {
      const Voice sut = personal_voice(base, seed);
      EXPECT_FALSE(test_variants.count(sut.variant)) << sut.describe();
      for (const Voice& other : voice_bank()) {
        if (other.split == Split::kTrain) continue;
        EXPECT_FALSE(sut.engine == other.engine && sut.language == other.language &&
                     sut.variant == other.variant && sut.pitch == other.pitch &&
                     sut.range == other.range && sut.rate_wpm == other.rate_wpm &&
                     sut.word_gap == other.word_gap && sut.shift == other.shift)
            << sut.describe() << " is " << other.describe();
      }
    }
  }
}

TEST(PersonalVoice, OneHundredFiftyPeopleGetManyVariantsAndSettings) {
  const auto bases = voices_for_split(Split::kTrain);
  std::set<std::string> variants, settings;
  for (uint64_t person = 0; person < 150; ++person) {
    const Voice sut = personal_voice(bases[person % bases.size()], 1000 + person);
    variants.insert(sut.variant);
    settings.insert(sut.describe());
  }
  EXPECT_GE(variants.size(), 40u);
  EXPECT_GE(settings.size(), 145u);
}

}  // namespace
}  // namespace mt::talker
