// The festival engine's own behaviour (festival_engine.h), beyond the conformance suite of
// speech_engine_test.cpp: its phones all map, its prosody settings act where festival supports
// them, its text is passed safely, and a dead festival process is replaced. Skips when
// festival or the voice is not installed.
#include "mt/talker/festival_engine.h"

#include <gtest/gtest.h>
#include <signal.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "mt/talker/festival_engine_testing.h"
#include "mt/talker/phonemes.h"

#include "audio_measure.h"

namespace mt::talker {
namespace {

Voice festival_voice(const char* speaker) {
  Voice v;
  v.name = std::string("t-") + speaker;
  v.engine = Engine::kFestival;
  v.language = "en-us";
  v.variant = speaker;
  return v;
}

bool installed(const std::string& speaker) {
  auto e = festival_engine();
  if (!e.ok()) return false;
  const auto s = (*e)->speakers();
  return std::find(s.begin(), s.end(), speaker) != s.end();
}

#define SKIP_UNLESS_INSTALLED(speaker) \
  if (!installed(speaker)) GTEST_SKIP() << "festival voice " << (speaker) << " not installed"

Utterance say(const std::string& text, const Voice& v) {
  auto e = festival_engine();
  EXPECT_TRUE(e.ok());
  if (!e.ok()) return {};
  auto u = (*e)->synthesize(text, v);
  EXPECT_TRUE(u.ok()) << v.describe() << ": " << (u.ok() ? "" : u.error().to_string());
  return u.ok() ? std::move(u).value() : Utterance{};
}

using testing::f0_track;
using testing::median;

const char* kLongText =
    "Yesterday, the judge's young nephew, a thoughtful boy, wrapped sixteen oranges in yellow "
    "paper; he then rushed outside, whistling, although the chilly autumn weather was awful. "
    "Would you measure the treasure, or should Ruth choose? Quickly, the azure vase broke! "
    "Button, bottle, rhythm, and prism: we usually hear them in ordinary words, don't we?";

TEST(FestivalEngine, EveryPhoneOfALongVariedTextMapsToTheInventory) {
  for (const char* speaker : {"kal_diphone", "ked_diphone", "cmu_us_slt_arctic_hts"}) {
    if (!installed(speaker)) continue;
    const Utterance sut = say(kLongText, festival_voice(speaker));
    ASSERT_GT(sut.phonemes.size(), 150u) << speaker;
    std::vector<std::string> distinct;
    for (const Phoneme& p : sut.phonemes) {
      EXPECT_TRUE(is_known_phoneme(p.symbol)) << speaker << ": " << p.symbol;
      if (std::find(distinct.begin(), distinct.end(), p.symbol) == distinct.end()) {
        distinct.push_back(p.symbol);
      }
    }
    EXPECT_GE(distinct.size(), 35u) << speaker << ": " << sut.phoneme_string;
  }
}

TEST(FestivalEngine, VowelsCarryStressAndWordsAreMarked) {
  SKIP_UNLESS_INSTALLED("kal_diphone");
  const Utterance sut = say("The important banana was delicious.", festival_voice("kal_diphone"));
  int stressed = 0, unstressed_vowels = 0, words = 0;
  for (const Phoneme& p : sut.phonemes) {
    const PhonemeInfo& info = phoneme_info(p.symbol);
    if (info.vowel) (p.stress > 0 ? stressed : unstressed_vowels)++;
    if (!info.vowel && info.manner != Manner::kSyllabic) {
      EXPECT_EQ(p.stress, 0) << p.symbol;
    }
    words += p.word_start ? 1 : 0;
  }
  EXPECT_EQ(words, 5);
  EXPECT_GE(stressed, 4);
  EXPECT_GE(unstressed_vowels, 4);
}

TEST(FestivalEngine, PitchRaisesTheDiphoneVoicesF0) {
  SKIP_UNLESS_INSTALLED("kal_diphone");
  Voice high = festival_voice("kal_diphone");
  high.pitch = 75;  // 25 % above the speaker's own
  const std::string text = "Maybe the puppy bit him when nobody was looking.";
  const double base = median(f0_track(say(text, festival_voice("kal_diphone")).audio));
  const double sut = median(f0_track(say(text, high).audio));
  ASSERT_GT(base, 60.0);
  EXPECT_NEAR(sut / base, 1.25, 0.08) << base << " Hz -> " << sut << " Hz";
}

TEST(FestivalEngine, RangeZeroFlattensTheDiphoneVoicesContour) {
  SKIP_UNLESS_INSTALLED("kal_diphone");
  Voice flat = festival_voice("kal_diphone");
  flat.range = 0;
  const std::string text = "Really? I never thought that the old mill would ever open again!";
  auto spread = [](std::vector<double> f) {
    std::sort(f.begin(), f.end());
    return f.empty() ? 0.0 : f[f.size() * 9 / 10] / f[f.size() / 10];
  };
  const double base = spread(f0_track(say(text, festival_voice("kal_diphone")).audio));
  const double sut = spread(f0_track(say(text, flat).audio));
  EXPECT_GT(base, 1.2);
  EXPECT_LT(sut, 1.0 + 0.5 * (base - 1.0)) << "90/10 percentile ratio " << base << " -> " << sut;
}

TEST(FestivalEngine, HtsVoiceIgnoresPitchAsDocumented) {
  SKIP_UNLESS_INSTALLED("cmu_us_slt_arctic_hts");
  Voice high = festival_voice("cmu_us_slt_arctic_hts");
  high.pitch = 75;
  const Utterance base = say("Maybe the puppy bit him.", festival_voice("cmu_us_slt_arctic_hts"));
  const Utterance sut = say("Maybe the puppy bit him.", high);
  EXPECT_TRUE(sut.audio.samples == base.audio.samples);
}

TEST(FestivalEngine, RateShortensEveryVoice) {
  for (const char* speaker : {"kal_diphone", "cmu_us_slt_arctic_hts"}) {
    if (!installed(speaker)) continue;
    Voice fast = festival_voice(speaker);
    fast.rate_wpm = 250;
    const std::string text = "She measured the treasure, although nobody usually watched.";
    const Utterance base = say(text, festival_voice(speaker));
    const Utterance sut = say(text, fast);
    // Speech, without the lead-in and final pauses, scales by 175 / 250.
    auto speech = [](const Utterance& u) {
      return u.phonemes[u.phonemes.size() - 2].end_s - u.phonemes[1].start_s;
    };
    ASSERT_GT(base.phonemes.size(), 4u);
    ASSERT_GT(sut.phonemes.size(), 4u);
    EXPECT_NEAR(speech(sut) / speech(base), 175.0 / 250.0, 0.07) << speaker;
  }
}

TEST(FestivalEngine, SettingsOfOneCallDoNotLeakIntoTheNext) {
  SKIP_UNLESS_INSTALLED("kal_diphone");
  const Voice plain = festival_voice("kal_diphone");
  Voice odd = plain;
  odd.pitch = 80;
  odd.range = 10;
  odd.rate_wpm = 300;
  const Utterance before = say("A royal garage.", plain);
  (void)say("Something in between.", odd);
  const Utterance sut = say("A royal garage.", plain);
  EXPECT_TRUE(sut.audio.samples == before.audio.samples);
}

TEST(FestivalEngine, TextWithQuotesAndBackslashesIsSpoken) {
  SKIP_UNLESS_INSTALLED("kal_diphone");
  const std::string text = "He said \"stop\" \\ and \"go\\\" then left; it's fine.";
  const Utterance sut = say(text, festival_voice("kal_diphone"));
  EXPECT_EQ(sut.text, text);
  int speech = 0;
  for (const Phoneme& p : sut.phonemes) speech += p.symbol == "_" ? 0 : 1;
  EXPECT_GE(speech, 20);
}

TEST(FestivalEngine, RefusesControlCharacters) {
  SKIP_UNLESS_INSTALLED("kal_diphone");
  auto e = festival_engine();
  ASSERT_TRUE(e.ok());
  auto r = (*e)->synthesize(std::string("Hello\x01 there."), festival_voice("kal_diphone"));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code(), Errc::kInvalidArgument);
  EXPECT_NE(r.error().message().find("control character"), std::string::npos);
  EXPECT_TRUE(say("Line one.\nLine two.", festival_voice("kal_diphone")).duration_s() > 0.5);
}

TEST(FestivalEngine, UnknownSpeakerNamesAPackage) {
  auto e = festival_engine();
  if (!e.ok()) GTEST_SKIP() << e.error().to_string();
  auto r = (*e)->synthesize("Hello.", festival_voice("kal_diphone_x"));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code(), Errc::kNotFound);
  EXPECT_NE(r.error().message().find("kal_diphone_x"), std::string::npos);
  EXPECT_NE(r.error().message().find("festvox"), std::string::npos);
  EXPECT_EQ(festival_voice_package("ked_diphone"), "festvox-kdlpc16k");
}

// Waits (up to 2 s) until child `pid` has ended: a zombie in /proc, or gone.
void wait_until_ended(int pid) {
  for (int i = 0; i < 200; ++i) {
    std::ifstream stat("/proc/" + std::to_string(pid) + "/stat");
    std::string line;
    if (!std::getline(stat, line)) return;
    const auto close = line.rfind(')');
    if (close != std::string::npos && close + 2 < line.size() && line[close + 2] == 'Z') return;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
}

TEST(FestivalEngine, AKilledFestivalProcessIsRestarted) {
  SKIP_UNLESS_INSTALLED("ked_diphone");
  const Voice v = festival_voice("ked_diphone");
  const Utterance before = say("Come home before noon.", v);
  const std::vector<int> pids = festival_worker_pids("ked_diphone");
  ASSERT_FALSE(pids.empty());
  for (int pid : pids) ASSERT_EQ(::kill(pid, SIGKILL), 0);
  for (int pid : pids) wait_until_ended(pid);
  const Utterance sut = say("Come home before noon.", v);
  EXPECT_TRUE(sut.audio.samples == before.audio.samples);
  for (int pid : festival_worker_pids("ked_diphone")) {
    EXPECT_EQ(std::find(pids.begin(), pids.end(), pid), pids.end()) << "old worker still listed";
  }
}

}  // namespace
}  // namespace mt::talker
