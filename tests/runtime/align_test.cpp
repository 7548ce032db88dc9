// mt::align: forced phone alignment with pocketsphinx on recordings Debian ships
// (pocketsphinx-testdata). Skips when the acoustic model or the recordings are absent.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "mt/align/align.h"

namespace mt::align {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

const std::string kGoForward = "/usr/share/pocketsphinx/test/data/goforward.raw";

bool have_model() {
  const AlignerOptions o;
  return fs::is_regular_file(fs::path(o.acoustic_model) / "mdef") && fs::is_regular_file(o.dictionary);
}

// Headerless 16 kHz mono s16le (the pocketsphinx convention).
std::vector<float> read_raw(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::vector<float> out;
  int16_t s = 0;
  while (in.read(reinterpret_cast<char*>(&s), sizeof s)) out.push_back(static_cast<float>(s) / 32768.0f);
  return out;
}

TEST(TranscriptWords, LowerCasesAndDropsPunctuationButKeepsApostrophes) {
  EXPECT_THAT(transcript_words("  Go, forward -- TEN meters! "),
              ElementsAre("go", "forward", "ten", "meters"));
  EXPECT_THAT(transcript_words("don't front-center."), ElementsAre("don't", "front", "center"));
  EXPECT_TRUE(transcript_words(" ... ").empty());
}

TEST(Aligner, GoForwardGivesThePhonesOfItsTranscriptInOrderInsideTheAudio) {
  if (!have_model() || !fs::exists(kGoForward)) GTEST_SKIP() << "pocketsphinx-en-us / -testdata absent";
  auto sut = Aligner::create();
  ASSERT_TRUE(sut.ok()) << sut.error().message();
  const std::vector<float> audio = read_raw(kGoForward);
  ASSERT_GT(audio.size(), 16000u);

  auto a = (*sut)->align(audio, "go forward ten meters");

  ASSERT_TRUE(a.ok()) << a.error().message();
  std::vector<std::string> speech;
  for (const auto& p : a->phones)
    if (p.phone != "sil") speech.push_back(p.phone);
  EXPECT_THAT(speech, ElementsAre("g", "ow", "f", "ao", "r", "w", "er", "d", "t", "eh", "n", "m",
                                  "iy", "t", "er", "z"));
  const double audio_s = static_cast<double>(audio.size()) / 16000.0;
  EXPECT_DOUBLE_EQ(a->audio_s, audio_s);
  double t = 0;
  for (const auto& p : a->phones) {
    EXPECT_GE(p.start_s, t - 1e-9) << p.phone;
    EXPECT_GT(p.end_s, p.start_s) << p.phone;
    EXPECT_LE(p.end_s, audio_s + 1e-9) << p.phone;
    t = p.end_s;
  }
  ASSERT_EQ(a->words.size(), 4u);
  EXPECT_EQ(a->words[1].word, "forward");
  EXPECT_EQ(a->words[1].pronunciation, "f ao r w er d");
  for (size_t w = 1; w < a->words.size(); ++w) EXPECT_GE(a->words[w].start_s, a->words[w - 1].end_s - 1e-9);
  // The recording starts with about half a second of silence (pocketsphinx-testdata).
  EXPECT_GT(a->words[0].start_s, 0.2);
}

TEST(Aligner, AWordNotInTheDictionaryIsAnErrorNamingIt) {
  if (!have_model()) GTEST_SKIP() << "pocketsphinx-en-us absent";
  auto sut = Aligner::create();
  ASSERT_TRUE(sut.ok()) << sut.error().message();
  auto a = (*sut)->align(std::vector<float>(16000, 0.0f), "go qxzvbrt ten");
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.error().code(), Errc::kInvalidArgument);
  EXPECT_THAT(a.error().message(), HasSubstr("'qxzvbrt'"));
}

TEST(Aligner, AudioTooShortForTheTranscriptFailsToAlign) {
  if (!have_model() || !fs::exists(kGoForward)) GTEST_SKIP() << "pocketsphinx-en-us / -testdata absent";
  auto sut = Aligner::create();
  ASSERT_TRUE(sut.ok()) << sut.error().message();
  std::vector<float> audio = read_raw(kGoForward);
  audio.resize(1600);  // 0.1 s
  auto a = (*sut)->align(audio, "go forward ten meters");
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.error().code(), Errc::kBadFormat);
  EXPECT_THAT(a.error().message(), HasSubstr("alignment failed"));
}

TEST(Aligner, OneAlignerAlignsSeveralRecordingsInTurn) {
  if (!have_model() || !fs::exists(kGoForward)) GTEST_SKIP() << "pocketsphinx-en-us / -testdata absent";
  auto sut = Aligner::create();
  ASSERT_TRUE(sut.ok()) << sut.error().message();
  const std::vector<float> audio = read_raw(kGoForward);
  auto first = (*sut)->align(audio, "go forward ten meters");
  auto other = (*sut)->align(audio, "go ten");  // another grammar in between
  auto again = (*sut)->align(audio, "go forward ten meters");
  ASSERT_TRUE(first.ok() && other.ok() && again.ok());
  ASSERT_EQ(first->phones.size(), again->phones.size());
  for (size_t i = 0; i < first->phones.size(); ++i) {
    EXPECT_EQ(first->phones[i].phone, again->phones[i].phone);
    EXPECT_DOUBLE_EQ(first->phones[i].start_s, again->phones[i].start_s);
  }
}

TEST(Aligner, AMissingAcousticModelIsNotFound) {
  AlignerOptions o;
  o.acoustic_model = "/nonexistent/en-us";
  auto sut = Aligner::create(o);
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_THAT(sut.error().message(), HasSubstr("/nonexistent/en-us"));
}

}  // namespace
}  // namespace mt::align
