#include "mt/talker/voices.h"

#include <gtest/gtest.h>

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
  std::set<std::tuple<std::string, std::string, int, int, int, int>> settings;
  for (const Voice& v : voice_bank()) {
    EXPECT_TRUE(
        settings.emplace(v.language, v.variant, v.pitch, v.range, v.rate_wpm, v.word_gap).second)
        << v.describe();
  }
}

TEST(VoiceBank, TestSplitUsesVariantsUnseenInTraining) {
  std::set<std::string> seen;  // variants of train and val
  for (const Voice& v : voice_bank()) {
    if (v.split != Split::kTest) seen.insert(v.variant);
  }
  const auto sut = voices_for_split(Split::kTest);
  ASSERT_GE(sut.size(), 3u);
  for (const Voice& v : sut) EXPECT_FALSE(seen.count(v.variant)) << v.describe();
}

TEST(VoiceBank, ValSplitCombinationsAreNotInTraining) {
  std::set<std::tuple<std::string, std::string>> train;
  for (const Voice& v : voices_for_split(Split::kTrain)) train.emplace(v.language, v.variant);
  const auto sut = voices_for_split(Split::kVal);
  ASSERT_GE(sut.size(), 2u);
  for (const Voice& v : sut) EXPECT_FALSE(train.count({v.language, v.variant})) << v.describe();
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

}  // namespace
}  // namespace mt::talker
