// What is flite's own (flite_engine.h); the common contract is speech_engine_test.cpp's. Every
// phone flite emits maps onto the inventory, the prosody mapping of voices.h is measured on the
// output (pitch by autocorrelation, rate by duration), kal's 8 kHz comes out at 16 kHz, and the
// stop segments flite reports already start at the closure silence.
#include "mt/talker/flite_engine.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <set>
#include <sstream>

#include "mt/talker/phonemes.h"

#include "audio_measure.h"

namespace mt::talker {
namespace {

constexpr const char* kLongText =
    "The quick brown fox jumps over the lazy dog. Jack's measure of joy, a thousand twisted "
    "thoughts: should we buy the beige azure cushions, or wear the heavy leather boots? Ninety "
    "young oysters choose the usual path; Ruth thought the zebra was vicious, although bottled "
    "water and a button rattled loudly. Anyhow, Houston's hungry hawk took a third, worthier "
    "chair. Ah, the genre of the vision! Pleasure, treasure, garage, rhythm, fjord, schism.";

Voice flite_voice(const std::string& speaker, int pitch = 50, int range = 50, int rate = 175) {
  Voice v;
  v.name = "t-flite-" + speaker;
  v.engine = Engine::kFlite;
  v.language = "en-us";
  v.variant = speaker;
  v.pitch = pitch;
  v.range = range;
  v.rate_wpm = rate;
  return v;
}

using testing::f0_track;
using testing::median;
using testing::rms;
using testing::spread;

class FliteEngineTest : public ::testing::Test {
 protected:
  void SetUp() override {
    auto e = flite_engine();
    ASSERT_TRUE(e.ok()) << e.error().to_string();
    sut_ = *e;
  }
  Utterance say(const std::string& text, const Voice& v) {
    auto u = sut_->synthesize(text, v);
    EXPECT_TRUE(u.ok()) << v.describe() << ": " << (u.ok() ? "" : u.error().to_string());
    return u.ok() ? std::move(u).value() : Utterance{};
  }
  const SpeechEngine* sut_ = nullptr;
};

TEST_F(FliteEngineTest, ListsItsFiveSpeakersInTheTableOrder) {
  const std::vector<std::string> speakers = sut_->speakers();
  ASSERT_EQ(speakers.size(), flite_speakers().size());
  for (std::size_t i = 0; i < speakers.size(); ++i)
    EXPECT_EQ(speakers[i], flite_speakers()[i].name);
  EXPECT_EQ(speakers, (std::vector<std::string>{"awb", "kal", "kal16", "rms", "slt"}));
}

TEST_F(FliteEngineTest, EveryPhoneOfALongVariedTextMapsForEverySpeaker) {
  for (const FliteSpeaker& s : flite_speakers()) {
    const Utterance u = say(kLongText, flite_voice(s.name));
    std::set<std::string> phones, symbols;
    std::istringstream in(u.phoneme_string);
    for (std::string p; in >> p;) {
      while (!p.empty() && std::isdigit(static_cast<unsigned char>(p.back()))) p.pop_back();
      phones.insert(p);
    }
    for (const Phoneme& p : u.phonemes) {
      EXPECT_TRUE(is_known_phoneme(p.symbol)) << s.name << ": " << p.symbol;
      symbols.insert(p.symbol);
    }
    for (const std::string& p : phones)
      EXPECT_TRUE(cmu_phone_symbol(p).ok()) << s.name << ": " << p;
    EXPECT_GE(phones.size(), 38u) << s.name << ": the text should exercise most of the phone set";
    EXPECT_GE(symbols.size(), 38u) << s.name;
  }
}

TEST_F(FliteEngineTest, MarksWordStartsAndVowelStress) {
  const Utterance u = say("Nobody usually remembers the famous umbrella.", flite_voice("slt"));
  int words = 0, primary = 0, unstressed_vowels = 0;
  for (const Phoneme& p : u.phonemes) {
    words += p.word_start ? 1 : 0;
    const PhonemeInfo& info = phoneme_info(p.symbol);
    if (!info.vowel) {
      EXPECT_EQ(p.stress, 0) << p.symbol;
      continue;
    }
    primary += p.stress == 2 ? 1 : 0;
    unstressed_vowels += p.stress == 0 ? 1 : 0;
  }
  EXPECT_EQ(words, 6);
  EXPECT_GE(primary, 6);
  EXPECT_GE(unstressed_vowels, 6);
  EXPECT_TRUE(u.phonemes.front().symbol == "_" && u.phonemes.back().symbol == "_");
}

TEST_F(FliteEngineTest, PitchMovesTheMedianF0ByOnePercentPerStepWherePossible) {
  const std::string text = "Maybe the puppy bit him, but nobody ever really knew why.";
  for (const FliteSpeaker& s : flite_speakers()) {
    const double own = median(f0_track(say(text, flite_voice(s.name)).audio));
    const double high = median(f0_track(say(text, flite_voice(s.name, 80)).audio));
    const double low = median(f0_track(say(text, flite_voice(s.name, 25)).audio));
    ASSERT_GT(own, 60.0) << s.name;
    if (s.controls_pitch) {
      EXPECT_NEAR(high / own, 1.30, 0.08) << s.name << ": " << own << " -> " << high << " Hz";
      EXPECT_NEAR(low / own, 0.75, 0.08) << s.name << ": " << own << " -> " << low << " Hz";
    } else {  // the documented limitation: the speaker keeps its own pitch
      EXPECT_NEAR(high / own, 1.0, 0.05) << s.name;
      EXPECT_NEAR(low / own, 1.0, 0.05) << s.name;
    }
  }
}

TEST_F(FliteEngineTest, RangeZeroFlattensThePitchContour) {
  const std::string text = "Maybe the puppy bit him, but nobody ever really knew why.";
  for (const FliteSpeaker& s : flite_speakers()) {
    if (!s.controls_pitch) continue;
    const double own = spread(f0_track(say(text, flite_voice(s.name)).audio));
    const double flat = spread(f0_track(say(text, flite_voice(s.name, 50, 0)).audio));
    const double wide = spread(f0_track(say(text, flite_voice(s.name, 50, 99)).audio));
    EXPECT_LT(flat, 0.5 * own) << s.name << ": p90-p10 " << own << " -> " << flat << " Hz";
    EXPECT_GT(wide, 1.3 * own) << s.name << ": p90-p10 " << own << " -> " << wide << " Hz";
  }
}

double speech_seconds(const Utterance& u) {
  double t = 0.0;
  for (const Phoneme& p : u.phonemes) t += p.symbol == "_" ? 0.0 : p.end_s - p.start_s;
  return t;
}

TEST_F(FliteEngineTest, RateStretchesTheSpeechBy175OverRate) {
  const std::string text = "Bring the big map to the boat before noon, please.";
  for (const FliteSpeaker& s : flite_speakers()) {
    const Utterance own = say(text, flite_voice(s.name));
    const Utterance slow = say(text, flite_voice(s.name, 50, 50, 100));
    const Utterance fast = say(text, flite_voice(s.name, 50, 50, 350));
    EXPECT_NEAR(speech_seconds(slow) / speech_seconds(own), 1.75, 0.15) << s.name;
    EXPECT_NEAR(speech_seconds(fast) / speech_seconds(own), 0.5, 0.08) << s.name;
    EXPECT_GT(slow.duration_s(), 1.4 * own.duration_s()) << s.name;
  }
}

TEST_F(FliteEngineTest, KalAtEightKilohertzComesOutAtSixteen) {
  ASSERT_EQ(flite_speakers()[1].native_rate_hz, 8000);
  const Utterance kal = say("Come home before noon.", flite_voice("kal"));
  const Utterance kal16 = say("Come home before noon.", flite_voice("kal16"));
  EXPECT_EQ(kal.audio.sample_rate, kSpeechSampleRate);
  EXPECT_NEAR(kal.duration_s(), kal16.duration_s(), 0.1 * kal16.duration_s());
  EXPECT_NEAR(kal.phonemes.back().end_s, kal.duration_s(), 1e-9);
  EXPECT_GT(rms(kal.audio, 0.0, kal.duration_s()), 0.01);
}

// flite_engine.h: flite's stop segment starts while the vowel before it is still dying away;
// the engine moves the start onto the closure silence (every /p/ and /k/ after a vowel, every
// speaker; /t/ is left out, en-us flaps it between vowels).
TEST_F(FliteEngineTest, VoicelessStopsStartAtTheClosureSilence) {
  const std::string text =
      "Peter picked a pepper. The cat took a kettle to the attic. Keep a tight cap on it.";
  for (const FliteSpeaker& s : flite_speakers()) {
    const Utterance u = say(text, flite_voice(s.name));
    int checked = 0;
    for (std::size_t i = 1; i < u.phonemes.size(); ++i) {
      const Phoneme& p = u.phonemes[i];
      if (p.symbol != "p" && p.symbol != "k") continue;
      if (!phoneme_info(u.phonemes[i - 1].symbol).vowel) continue;
      EXPECT_EQ(p.event_s, p.start_s);
      EXPECT_EQ(u.phonemes[i - 1].end_s, p.start_s);
      ++checked;
      const double before = rms(u.audio, p.start_s - 0.040, p.start_s);
      const double closure = rms(u.audio, p.start_s + 0.003, p.start_s + 0.015);
      EXPECT_LT(closure, 0.35 * before) << s.name << ": the /" << p.symbol << "/ at " << p.start_s;
    }
    EXPECT_GE(checked, 8) << s.name;
  }
}

TEST_F(FliteEngineTest, TheCallersRandDoesNotChangeTheSamples) {
  const Voice v = flite_voice("awb");  // clustergen: its excitation noise uses rand()
  std::srand(7);
  const Utterance a = say("A royal garage usually shares the pleasure.", v);
  std::srand(12345);
  (void)std::rand();
  const Utterance b = say("A royal garage usually shares the pleasure.", v);
  EXPECT_TRUE(a.audio.samples == b.audio.samples);
}

TEST_F(FliteEngineTest, RefusesOtherEnginesVoicesAndNamesThePackageForAnUnknownSpeaker) {
  Voice espeak = flite_voice("awb");
  espeak.engine = Engine::kEspeak;
  EXPECT_EQ(sut_->synthesize("Hello.", espeak).error().code(), Errc::kInvalidArgument);
  auto r = sut_->synthesize("Hello.", flite_voice("ked"));
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code(), Errc::kNotFound);
  EXPECT_NE(r.error().message().find("\"ked\""), std::string::npos) << r.error().message();
  EXPECT_NE(r.error().message().find("flite1-dev"), std::string::npos) << r.error().message();
}

}  // namespace
}  // namespace mt::talker
