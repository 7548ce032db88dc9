#include "mt/talker/speech.h"

#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>
#include <thread>

#include "mt/talker/phonemes.h"
#include "mt/talker/sentences.h"

#include "audio_measure.h"

namespace mt::talker {
namespace {

Voice voice(const std::string& name) {
  auto v = find_voice(name);
  EXPECT_TRUE(v.ok()) << name;
  return v.ok() ? *v : voice_bank().front();
}

Utterance say(const std::string& text, const Voice& v) {
  auto u = synthesize(text, v);
  EXPECT_TRUE(u.ok()) << v.describe() << ": " << (u.ok() ? "" : u.error().to_string());
  return u.ok() ? std::move(u).value() : Utterance{};
}

using testing::rms;

// The timeline invariants of speech.h: phonemes tile [0, duration], in order, without gaps or
// overlaps, each longer than zero.
void expect_valid_timeline(const Utterance& u) {
  ASSERT_FALSE(u.phonemes.empty()) << u.text;
  const double d = u.duration_s();
  EXPECT_EQ(u.phonemes.front().start_s, 0.0) << u.text;
  EXPECT_NEAR(u.phonemes.back().end_s, d, 1e-9) << u.text;
  for (std::size_t i = 0; i < u.phonemes.size(); ++i) {
    const Phoneme& p = u.phonemes[i];
    EXPECT_LT(p.start_s, p.end_s) << u.text << " #" << i << " " << p.symbol;
    EXPECT_GE(p.start_s, 0.0);
    EXPECT_LE(p.end_s, d);
    EXPECT_GE(p.event_s, p.start_s);
    EXPECT_LT(p.event_s, p.end_s + 1e-9);
    if (i > 0) {
      EXPECT_EQ(p.start_s, u.phonemes[i - 1].end_s) << u.text << " #" << i;
      EXPECT_FALSE(p.symbol == "_" && u.phonemes[i - 1].symbol == "_") << "unmerged pauses";
    }
    EXPECT_GE(p.stress, 0);
    EXPECT_LE(p.stress, 2);
  }
}

TEST(Speech, GivesSixteenKilohertzMonoOfTheResampledLength) {
  const Utterance sut = say("The quick brown fox jumps over the lazy dog.", voice("us-m1"));
  EXPECT_EQ(sut.audio.sample_rate, 16000);
  EXPECT_EQ(sut.audio.channels, 1);
  ASSERT_GT(sut.espeak_frames, 22050u);
  EXPECT_EQ(sut.audio.frames(),
            static_cast<std::size_t>(std::llround(sut.espeak_frames * 16000.0 / 22050.0)));
  EXPECT_GT(rms(sut.audio, 0.0, sut.duration_s()), 0.02);
  for (float s : sut.audio.samples) ASSERT_LE(std::abs(s), 1.0f);
}

TEST(Speech, TimingsAreMonotonicContiguousAndInsideTheAudio) {
  for (const char* name :
       {"us-m1", "gb-f2", "sc-m2", "us-m6-fast", "gb-klatt3-gap", "test-rp-whisperf"}) {
    for (const char* text : {"Peter picked a pepper.", "Well, that is odd, isn't it?",
                             "She measured the treasure, although nobody usually watched."}) {
      expect_valid_timeline(say(text, voice(name)));
    }
  }
}

TEST(Speech, MarksWordStartsStressAndPauses) {
  const Utterance sut = say("Peter picked a pepper.", voice("us-m1"));
  int words = 0;
  for (const Phoneme& p : sut.phonemes) words += p.word_start ? 1 : 0;
  EXPECT_EQ(words, 4);
  EXPECT_EQ(sut.phonemes.front().symbol, "_");  // lead-in silence
  EXPECT_EQ(sut.phonemes.back().symbol, "_");   // end-of-utterance pause
  // "Peter" = p'i:t#3: the first vowel has primary stress, the last none.
  ASSERT_GE(sut.phonemes.size(), 5u);
  EXPECT_EQ(sut.phonemes[1].symbol, "p");
  EXPECT_TRUE(sut.phonemes[1].word_start);
  EXPECT_EQ(sut.phonemes[2].symbol, "i:");
  EXPECT_EQ(sut.phonemes[2].stress, 2);
  EXPECT_EQ(sut.phonemes[4].stress, 0);
}

// The experiment behind speech.h's "How the timings relate to the audio": espeak-ng reports a
// voiceless stop at its burst, and its closure is the silence before it.
TEST(Speech, StopClosureLinesUpWithSilence) {
  const Utterance sut = say("Peter picked a pepper.", voice("us-m1"));
  int moved = 0;
  for (const Phoneme& p : sut.phonemes) {
    if (p.symbol != "p") continue;
    if (p.event_s > p.start_s) {
      ++moved;
      EXPECT_GE(p.event_s - p.start_s, 0.010);
      EXPECT_LT(rms(sut.audio, p.start_s + 0.002, p.event_s - 0.003), 0.004) << "closure is silent";
      EXPECT_GT(rms(sut.audio, p.event_s, p.event_s + 0.030), 0.01) << "burst after the event";
      if (&p != &sut.phonemes[1]) {  // the first follows the lead-in silence
        EXPECT_GT(rms(sut.audio, p.start_s - 0.030, p.start_s), 0.01) << "sound before the closure";
      }
    }
  }
  EXPECT_GE(moved, 3);  // pIcked, pEpper, pepPer (the first follows the lead-in silence)
}

TEST(Speech, SameTextAndVoiceGiveTheSameSamples) {
  const Voice v = voice("rp-f3");  // f3 has breath noise and an echo: both stateful in espeak-ng
  const Utterance a = say("A royal garage usually shares the pleasure.", v);
  (void)say("Something else in between, to disturb any state.", voice("us-whisper"));
  const Utterance b = say("A royal garage usually shares the pleasure.", v);
  ASSERT_EQ(a.audio.samples.size(), b.audio.samples.size());
  EXPECT_TRUE(a.audio.samples == b.audio.samples);
  EXPECT_EQ(a.phonemes_json(), b.phonemes_json());
}

TEST(Speech, ParallelCallsGiveTheSameResultAsSequentialOnes) {
  const std::string texts[2] = {"The boy enjoyed the thick orange cheese.",
                                "Where are those curious wooden flowers?"};
  const Voice voices[2] = {voice("nyc-f5"), voice("us-klatt")};
  Utterance seq[2] = {say(texts[0], voices[0]), say(texts[1], voices[1])};
  Utterance par[2];
  std::thread t0([&] { par[0] = say(texts[0], voices[0]); });
  std::thread t1([&] { par[1] = say(texts[1], voices[1]); });
  t0.join();
  t1.join();
  for (int i = 0; i < 2; ++i) EXPECT_TRUE(seq[i].audio.samples == par[i].audio.samples) << i;
}

// A rough voice fingerprint: median F0 by autocorrelation over voiced 40 ms frames, and the
// zero-crossing rate (a cheap stand-in for the spectral centroid).
struct Fingerprint {
  double f0 = 0.0, zcr = 0.0, duration = 0.0;
};

Fingerprint fingerprint(const sim::AudioClip& a) {
  Fingerprint fp;
  fp.duration = a.frames() / static_cast<double>(a.sample_rate);
  std::vector<double> f0s;
  const std::size_t frame = 640, hop = 320;
  std::size_t crossings = 0;
  for (std::size_t i = 1; i < a.frames(); ++i)
    crossings += (a.samples[i - 1] < 0) != (a.samples[i] < 0);
  fp.zcr = crossings / fp.duration;
  for (std::size_t s = 0; s + frame < a.frames(); s += hop) {
    const float* x = &a.samples[s];
    double e0 = 0.0;
    for (std::size_t i = 0; i < frame; ++i) e0 += x[i] * x[i];
    if (e0 / frame < 1e-3) continue;
    double best = 0.0;
    int best_lag = 0;
    for (int lag = 16000 / 400; lag <= 16000 / 60; ++lag) {
      double r = 0.0;
      for (std::size_t i = 0; i + lag < frame; ++i) r += x[i] * x[i + lag];
      if (r > best) best = r, best_lag = lag;
    }
    if (best > 0.5 * e0 && best_lag > 0) f0s.push_back(16000.0 / best_lag);
  }
  if (!f0s.empty()) {
    std::nth_element(f0s.begin(), f0s.begin() + f0s.size() / 2, f0s.end());
    fp.f0 = f0s[f0s.size() / 2];
  }
  return fp;
}

TEST(Speech, EveryVoiceSynthesisesAndTheVoicesAreDistinct) {
  const std::string text = "The young judge enjoyed a quiet voyage across the northern hills.";
  std::vector<std::pair<Voice, Fingerprint>> fps;
  for (const Voice& v : voice_bank()) {
    const Utterance u = say(text, v);
    ASSERT_GT(u.audio.frames(), 16000u) << v.describe();
    expect_valid_timeline(u);
    fps.emplace_back(v, fingerprint(u.audio));
    RecordProperty(v.name, std::to_string(fps.back().second.f0) + " Hz, zcr " +
                               std::to_string(fps.back().second.zcr) + ", " +
                               std::to_string(fps.back().second.duration) + " s");
  }
  double lo = 1e9, hi = 0;
  for (std::size_t i = 0; i < fps.size(); ++i) {
    if (fps[i].second.f0 > 0) lo = std::min(lo, fps[i].second.f0);
    hi = std::max(hi, fps[i].second.f0);
    for (std::size_t j = i + 1; j < fps.size(); ++j) {
      const Fingerprint& a = fps[i].second;
      const Fingerprint& b = fps[j].second;
      // Pitch, brightness or tempo differ by at least 3 %.
      // Whispering voices have no F0: they are told apart from voiced ones by it, from each
      // other by the rest.
      const double df0 = (a.f0 > 0 && b.f0 > 0)     ? std::abs(std::log(a.f0 / b.f0))
                         : (a.f0 > 0) != (b.f0 > 0) ? 1.0
                                                    : 0.0;
      const double d = std::max(
          {df0, std::abs(std::log(a.zcr / b.zcr)), std::abs(std::log(a.duration / b.duration))});
      EXPECT_GT(d, 0.03) << fps[i].first.describe() << " vs " << fps[j].first.describe();
    }
  }
  EXPECT_GT(hi / lo, 1.8) << "female and male pitch";
}

// Every variant a training person's own voice may take is one espeak-ng has, and sounds unlike
// the accent's default voice (espeak-ng falls back to the default for an unknown variant, so
// synthesising alone would not tell; the synthesis is deterministic, so a fallback measures 0;
// the least different variant, "max", which only changes formant heights, measures 0.006).
TEST(Speech, EveryTrainingVariantSynthesisesAndChangesTheVoice) {
  const std::string text = "The young judge enjoyed a quiet voyage across the northern hills.";
  Voice plain = voice("us-m1");
  plain.variant = "";
  const Fingerprint base = fingerprint(say(text, plain).audio);
  for (const Variant& var : training_variants()) {
    Voice v = plain;
    v.variant = var.name;
    const Utterance u = say(text, v);
    ASSERT_GT(u.audio.frames(), 16000u) << v.describe();
    const Fingerprint sut = fingerprint(u.audio);
    const double df0 = sut.f0 > 0 && base.f0 > 0 ? std::abs(std::log(sut.f0 / base.f0)) : 1.0;
    const double d = std::max({df0,
                               std::abs(std::log(sut.zcr / base.zcr)),
                               std::abs(std::log(sut.duration / base.duration))});
    EXPECT_GT(d, 0.002) << v.describe() << " sounds like " << plain.describe();
  }
}

TEST(Speech, EveryEmittedSymbolIsInTheInventory) {
  auto gen = SentenceGenerator::create(99, Split::kTrain);
  ASSERT_TRUE(gen.ok()) << gen.error().to_string();
  std::map<std::string, std::set<std::string>> unknown;  // language → symbols
  std::set<std::string> languages;
  for (const Voice& v : voice_bank()) {
    if (!languages.insert(v.language).second) continue;  // one voice per accent
    for (int i = 0; i < 25; ++i) {
      const Utterance u = say(gen->next(), v);
      for (const Phoneme& p : u.phonemes) {
        if (!is_known_phoneme(p.symbol)) unknown[v.language].insert(p.symbol);
      }
    }
  }
  EXPECT_GE(languages.size(), 8u);
  for (const auto& [lang, syms] : unknown) {
    for (const std::string& s : syms) ADD_FAILURE() << lang << " emits unknown symbol " << s;
  }
}

TEST(Speech, ThreeHundredTrainSentencesCoverTheEnUsPhonemes) {
  auto gen = SentenceGenerator::create(2024, Split::kTrain);
  ASSERT_TRUE(gen.ok()) << gen.error().to_string();
  std::set<std::string> seen;
  for (int i = 0; i < 300; ++i) {
    for (const Phoneme& p : say(gen->next(), voice("us-m1")).phonemes) seen.insert(p.symbol);
  }
  for (const std::string& s : core_phonemes_en_us()) EXPECT_TRUE(seen.count(s)) << "missing " << s;
}

TEST(Speech, UnknownLanguageIsNotFoundNamingTheVoice) {
  Voice v = voice("us-m1");
  v.name = "martian";
  v.language = "xx-mars";
  const auto sut = synthesize("Hello.", v);
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("martian"), std::string::npos) << sut.error().message();
  EXPECT_NE(sut.error().message().find("xx-mars"), std::string::npos) << sut.error().message();
}

TEST(Speech, UnknownVariantIsNotFoundNamingTheVoice) {
  Voice v = voice("us-m1");
  v.name = "ghost";
  v.variant = "nosuchvariant";
  const auto sut = synthesize("Hello.", v);
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("ghost"), std::string::npos) << sut.error().message();
  EXPECT_NE(sut.error().message().find("nosuchvariant"), std::string::npos);
}

TEST(Speech, MissingDataPathIsNotFoundNamingThePath) {
  const auto sut = Synthesizer::instance(SpeechConfig{"/nonexistent/espeak"});
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("/nonexistent/espeak"), std::string::npos);
}

TEST(Speech, EmptyTextAndBadSettingsAreInvalidArguments) {
  EXPECT_EQ(synthesize("  ", voice("us-m1")).error().code(), Errc::kInvalidArgument);
  Voice v = voice("us-m1");
  v.rate_wpm = 10;
  EXPECT_EQ(synthesize("Hello.", v).error().code(), Errc::kInvalidArgument);
}

TEST(Speech, PhonemesJsonListsEveryPhoneme) {
  const Utterance sut = say("Hello there.", voice("gb-m3"));
  const std::string json = sut.phonemes_json();
  ASSERT_GE(json.size(), 2u);
  EXPECT_EQ(json.front(), '[');
  EXPECT_EQ(json.back(), ']');
  std::size_t n = 0;
  for (std::size_t at = json.find("\"p\":"); at != std::string::npos;
       at = json.find("\"p\":", at + 1))
    ++n;
  EXPECT_EQ(n, sut.phonemes.size());
}

}  // namespace
}  // namespace mt::talker
