// The conformance suite of speech_engine.h: every engine, through talker::synthesize(), gives
// a valid timeline in the talker's inventory, stop closures on silence, the same bytes for the
// same text and voice whatever came before, and the same result from parallel calls. One
// instantiation per engine (a voice of it); an engine that is not installed skips.
#include "mt/talker/speech_engine.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <thread>

#include "mt/talker/phonemes.h"

#include "audio_measure.h"

namespace mt::talker {
namespace {

struct EngineCase {
  const char* label;
  Voice voice;
};

Voice make_voice(const char* name, Engine engine, const char* language, const char* speaker,
                 Gender gender, double shift = 1.0) {
  Voice v;
  v.name = name;
  v.engine = engine;
  v.language = language;
  v.variant = speaker;
  v.gender = gender;
  v.shift = shift;
  return v;
}

using testing::rms;

class SpeechEngineConformance : public ::testing::TestWithParam<EngineCase> {
 protected:
  void SetUp() override {
    auto e = speech_engine(GetParam().voice.engine);
    if (!e.ok()) GTEST_SKIP() << engine_name(GetParam().voice.engine) << ": " << e.error().to_string();
  }
  Utterance say(const std::string& text, const Voice& v) {
    auto u = synthesize(text, v);
    EXPECT_TRUE(u.ok()) << v.describe() << ": " << (u.ok() ? "" : u.error().to_string());
    return u.ok() ? std::move(u).value() : Utterance{};
  }
  Utterance say(const std::string& text) { return say(text, GetParam().voice); }
};

TEST_P(SpeechEngineConformance, GivesSixteenKilohertzMonoSpeech) {
  const Utterance sut = say("The quick brown fox jumps over the lazy dog.");
  EXPECT_EQ(sut.audio.sample_rate, kSpeechSampleRate);
  EXPECT_EQ(sut.audio.channels, 1);
  EXPECT_GT(sut.duration_s(), 1.0);
  EXPECT_LT(sut.duration_s(), 6.0);
  EXPECT_GT(rms(sut.audio, 0.0, sut.duration_s()), 0.01);
  for (float s : sut.audio.samples) ASSERT_LE(std::abs(s), 1.0f);
}

TEST_P(SpeechEngineConformance, TimingsTileTheAudioInOrderWithKnownSymbols) {
  for (const char* text : {"Peter picked a pepper.", "Well, that is odd, isn't it?",
                           "She measured the treasure, although nobody usually watched."}) {
    const Utterance u = say(text);
    ASSERT_FALSE(u.phonemes.empty()) << text;
    EXPECT_EQ(u.phonemes.front().start_s, 0.0) << text;
    EXPECT_NEAR(u.phonemes.back().end_s, u.duration_s(), 1e-9) << text;
    int speech = 0;
    for (std::size_t i = 0; i < u.phonemes.size(); ++i) {
      const Phoneme& p = u.phonemes[i];
      EXPECT_LT(p.start_s, p.end_s) << text << " #" << i << " " << p.symbol;
      EXPECT_GE(p.event_s, p.start_s) << text << " #" << i;
      EXPECT_LE(p.event_s, p.end_s + 1e-9) << text << " #" << i;
      EXPECT_TRUE(is_known_phoneme(p.symbol)) << text << ": \"" << p.symbol << "\"";
      if (i > 0) {
        EXPECT_EQ(p.start_s, u.phonemes[i - 1].end_s) << text << " #" << i;
        EXPECT_FALSE(p.symbol == "_" && u.phonemes[i - 1].symbol == "_") << "unmerged pauses";
      }
      speech += p.symbol == "_" ? 0 : 1;
    }
    EXPECT_GE(speech, 10) << text;
  }
}

TEST_P(SpeechEngineConformance, BilabialsAreThereAndSealTheLips) {
  const Utterance sut = say("Peter picked a pepper, maybe by the bump.");
  int closures = 0;
  for (const Phoneme& p : sut.phonemes) closures += phoneme_info(p.symbol).closure ? 1 : 0;
  EXPECT_GE(closures, 8);  // p p p p m b b m p
}

// A voiceless stop starts at its closure: the start of the silence before the burst.
TEST_P(SpeechEngineConformance, VoicelessStopClosureLinesUpWithSilence) {
  const Utterance sut = say("Peter picked a pepper.");
  int checked = 0;
  for (std::size_t i = 2; i < sut.phonemes.size(); ++i) {
    const Phoneme& p = sut.phonemes[i];
    if (p.symbol != "p" || sut.phonemes[i - 1].symbol == "_") continue;
    ++checked;
    const double loud = rms(sut.audio, p.start_s - 0.040, p.start_s);
    const double closure = rms(sut.audio, p.start_s + 0.003, p.start_s + 0.015);
    EXPECT_LT(closure, 0.35 * loud) << "the /p/ at " << p.start_s << " s starts in sound";
  }
  EXPECT_GE(checked, 2);
}

TEST_P(SpeechEngineConformance, SameTextAndVoiceGiveTheSameSamples) {
  const Utterance a = say("A royal garage usually shares the pleasure.");
  (void)say("Something else in between, to disturb any state.");
  const Utterance b = say("A royal garage usually shares the pleasure.");
  ASSERT_EQ(a.audio.samples.size(), b.audio.samples.size());
  EXPECT_TRUE(a.audio.samples == b.audio.samples);
  ASSERT_EQ(a.phonemes.size(), b.phonemes.size());
  for (std::size_t i = 0; i < a.phonemes.size(); ++i) {
    EXPECT_EQ(a.phonemes[i].symbol, b.phonemes[i].symbol);
    EXPECT_EQ(a.phonemes[i].start_s, b.phonemes[i].start_s);
  }
}

TEST_P(SpeechEngineConformance, ParallelCallsGiveTheSameResultAsSequentialOnes) {
  const std::string texts[3] = {"Bring the big map to the boat.", "Come home before noon.",
                                "Maybe the puppy bit him."};
  Utterance seq[3], par[3];
  for (int i = 0; i < 3; ++i) seq[i] = say(texts[i]);
  std::thread threads[3];
  for (int i = 0; i < 3; ++i) threads[i] = std::thread([&, i] { par[i] = say(texts[i]); });
  for (std::thread& t : threads) t.join();
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(seq[i].audio.samples == par[i].audio.samples) << texts[i];
}

TEST_P(SpeechEngineConformance, ShiftKeepsTheDurationAndRaisesTheSound) {
  Voice high = GetParam().voice;
  high.shift = 1.15;
  const Utterance base = say("Maybe the puppy bit him.");
  const Utterance sut = say("Maybe the puppy bit him.", high);
  EXPECT_NEAR(sut.duration_s(), base.duration_s(), 0.12 * base.duration_s());
  EXPECT_NEAR(sut.phonemes.back().end_s, sut.duration_s(), 1e-9);
  EXPECT_FALSE(sut.audio.samples == base.audio.samples);
}

TEST_P(SpeechEngineConformance, RefusesEmptyTextAndAnUnknownSpeaker) {
  EXPECT_EQ(synthesize("  ", GetParam().voice).error().code(), Errc::kInvalidArgument);
  Voice v = GetParam().voice;
  v.variant = "nobody_like_this";
  auto r = synthesize("Hello there.", v);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code(), Errc::kNotFound);
  EXPECT_NE(r.error().to_string().find("nobody_like_this"), std::string::npos);
}

TEST_P(SpeechEngineConformance, ListsItsSpeakers) {
  auto e = speech_engine(GetParam().voice.engine);
  ASSERT_TRUE(e.ok());
  const auto speakers = (*e)->speakers();
  EXPECT_NE(std::find(speakers.begin(), speakers.end(), GetParam().voice.variant), speakers.end());
}

// One voice per engine; engines add theirs here.
INSTANTIATE_TEST_SUITE_P(
    Engines, SpeechEngineConformance,
    ::testing::Values(EngineCase{"espeak", make_voice("c-espeak", Engine::kEspeak, "en-us", "m1",
                                                      Gender::kMale)},
                      EngineCase{"flite_awb", make_voice("c-flite-awb", Engine::kFlite,
                                                         "en-gb-scotland", "awb", Gender::kMale)},
                      EngineCase{"flite_slt", make_voice("c-flite-slt", Engine::kFlite, "en-us",
                                                         "slt", Gender::kFemale)},
                      EngineCase{"flite_kal16", make_voice("c-flite-kal16", Engine::kFlite,
                                                           "en-us", "kal16", Gender::kMale)},
                      EngineCase{"festival_kal", make_voice("c-fest-kal", Engine::kFestival,
                                                            "en-us", "kal_diphone", Gender::kMale)},
                      EngineCase{"festival_slt",
                                 make_voice("c-fest-slt", Engine::kFestival, "en-us",
                                            "cmu_us_slt_arctic_hts", Gender::kFemale)}),
    [](const ::testing::TestParamInfo<EngineCase>& param_info) {
      return std::string(param_info.param.label);
    });

TEST(CmuPhones, EveryPhoneMapsToAnInventorySymbol) {
  for (const CmuPhone& p : cmu_phone_table()) {
    for (int stress : {0, 1}) {
      auto sym = cmu_phone_symbol(p.cmu, stress);
      ASSERT_TRUE(sym.ok()) << p.cmu;
      EXPECT_TRUE(is_known_phoneme(*sym)) << p.cmu << " -> " << *sym;
    }
  }
  EXPECT_GE(cmu_phone_table().size(), 39u + 4u);
}

TEST(CmuPhones, BilabialsCloseTheLipsAndCaseIsIgnored) {
  for (const char* p : {"p", "B", "m", "em"}) {
    EXPECT_TRUE(phoneme_info(*cmu_phone_symbol(p)).closure) << p;
  }
  EXPECT_EQ(*cmu_phone_symbol("AH", 0), "@");
  EXPECT_EQ(*cmu_phone_symbol("ah", 1), "V");
  EXPECT_EQ(*cmu_phone_symbol("SIL"), "_");
  EXPECT_EQ(cmu_phone_symbol("qq").error().code(), Errc::kNotFound);
}

TEST(Engines, NamesRoundTrip) {
  for (Engine e : {Engine::kEspeak, Engine::kFlite, Engine::kFestival}) {
    EXPECT_EQ(*parse_engine(engine_name(e)), e);
  }
  EXPECT_FALSE(parse_engine("sam").ok());
}

}  // namespace
}  // namespace mt::talker
