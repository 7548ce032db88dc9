// Specification of the talker's animation (animation.h; issue 3, sections 3 and 6): lip
// closure on /p b m/, no interpenetration, /f v/, anticipatory rounding, jaw and loudness,
// blinks, brows, gaze, determinism, input handling and cost.
#include "mt/talker/animation.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <iostream>
#include <map>

#include "animation_fixture.h"
#include "mt/talker/phonemes.h"
#include "mt/talker/voices.h"

namespace mt::talker {
namespace {

using testing::animator;
using testing::audio_for;
using testing::channel;
using testing::face_model;
using testing::measured_gaps;
using testing::phonemes_of;
using testing::random_identity;
using testing::Seg;
using testing::track;

constexpr double kFrameS = 1.0 / kAnimationFps;

uint32_t nearest_frame(double t) { return static_cast<uint32_t>(std::lround(t / kFrameS)); }

Animation animate_ok(std::span<const Phoneme> phonemes, std::span<const float> audio,
                     const std::vector<float>& identity, const SpeakerStyle& style, uint64_t seed) {
  auto a = animator()->animate(phonemes, audio, identity, style, seed);
  EXPECT_TRUE(a.ok()) << (a.ok() ? "" : a.error().to_string());
  return a.ok() ? std::move(a).value() : Animation{};
}

// Espeak-ng utterances, synthesised once per (text, voice).
const Utterance& utterance(const std::string& text, const std::string& voice_name) {
  static std::map<std::pair<std::string, std::string>, Utterance> cache;
  auto key = std::make_pair(text, voice_name);
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  auto v = find_voice(voice_name);
  EXPECT_TRUE(v.ok()) << voice_name;
  auto u = synthesize(text, v.ok() ? *v : voice_bank().front());
  EXPECT_TRUE(u.ok()) << text << ": " << (u.ok() ? "" : u.error().to_string());
  return cache[key] = u.ok() ? std::move(u).value() : Utterance{};
}

// A long synthetic monologue: sentences of CV syllables with stress, separated by pauses.
std::vector<Phoneme> monologue(double seconds, uint64_t seed) {
  std::mt19937_64 rng(seed);
  const char* vowels[] = {"a", "i:", "u:", "E", "O:", "@", "aI", "eI", "V", "I"};
  const char* cons[] = {"p", "b", "m", "t", "d", "n", "s", "z", "f", "v",
                        "k", "g", "l", "r", "w", "S", "h", "T", "D", "j"};
  std::uniform_int_distribution<int> pick_v(0, 9), pick_c(0, 19), words(4, 9);
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  std::vector<Seg> segs = {{"_", 0.4}};
  double t = 0.4;
  while (t < seconds) {
    const int syllables = words(rng) * 2;
    for (int s = 0; s < syllables; ++s) {
      const double c = 0.05 + 0.06 * u01(rng), v = 0.08 + 0.12 * u01(rng);
      const int stress = u01(rng) < 0.3 ? 2 : 0;
      segs.push_back({cons[pick_c(rng)], c});
      segs.push_back({vowels[pick_v(rng)], stress == 2 ? v + 0.05 : v, stress});
      t += c + v;
    }
    const double pause = 0.5 + 1.5 * u01(rng);
    segs.push_back({"_", pause});
    t += pause;
  }
  return phonemes_of(segs);
}

// --- Timing and shape --------------------------------------------------------------------

TEST(Animation, FrameCountIsFloorOfThirtyPerSecond) {
  EXPECT_EQ(animation_frame_count(0), 0u);
  EXPECT_EQ(animation_frame_count(533), 0u);  // 30 · 533 / 16000 = 0.999
  EXPECT_EQ(animation_frame_count(534), 1u);
  EXPECT_EQ(animation_frame_count(16000), 30u);
  EXPECT_EQ(animation_frame_count(16000 * 60 + 1), 1800u);
}

TEST(Animation, GivesOneRowOfClampedWeightsPerFrame) {
  MT_REQUIRE_FACE_MODEL();
  const Utterance& u = utterance("The quick brown fox jumps over the lazy dog.", "us-m1");
  for (uint64_t seed : {1u, 2u, 3u}) {
    auto sut = animator()->animate(u, random_identity(seed), SpeakerStyle::random(seed), seed);
    ASSERT_TRUE(sut.ok()) << sut.error().to_string();
    EXPECT_EQ(sut->frames, animation_frame_count(u.audio.frames()));
    EXPECT_EQ(sut->channels, face_model()->expression_count());
    ASSERT_EQ(sut->weights.size(), std::size_t{sut->frames} * sut->channels);
    for (float w : sut->weights) {
      ASSERT_TRUE(std::isfinite(w));
      ASSERT_GE(w, 0.0f);
      ASSERT_LE(w, 1.0f);
    }
  }
}

TEST(Animation, ZeroLengthUtteranceGivesNoFrames) {
  MT_REQUIRE_FACE_MODEL();
  auto sut = animator()->animate({}, {}, {}, SpeakerStyle{}, 7);
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(sut->frames, 0u);
  EXPECT_TRUE(sut->weights.empty());
  EXPECT_TRUE(sut->blinks.empty());
}

TEST(Animation, SilenceOnlyRestsTheMouthButKeepsTheFaceAlive) {
  MT_REQUIRE_FACE_MODEL();
  const std::vector<Phoneme> pause = phonemes_of({{"_", 20.0}});
  const std::vector<float> quiet(20 * kSpeechSampleRate, 0.0f);
  const std::vector<float> identity = random_identity(11);
  for (const std::vector<Phoneme>& phonemes : {pause, std::vector<Phoneme>{}}) {
    const Animation sut = animate_ok(phonemes, quiet, identity, SpeakerStyle{}, 5);
    ASSERT_EQ(sut.frames, 600u);
    const std::vector<float> jaw = track(sut, "jawOpen");
    const auto [lo, hi] = std::minmax_element(jaw.begin(), jaw.end());
    EXPECT_LT(*hi, 0.03f) << "mouth at rest";
    EXPECT_GT(*hi - *lo, 1e-3f) << "not frozen: tiny idle motion";
    for (uint32_t f = 0; f < sut.frames; ++f) {
      const auto g = measured_gaps(*face_model(), identity, sut.frame(f));
      for (double v : g) {
        ASSERT_LT(v, 1.5) << "lips (nearly) together at rest, frame " << f;
        ASSERT_GE(v, -3.0) << "frame " << f;
      }
    }
    EXPECT_GE(sut.blinks.size(), 2u) << "the upper face goes on";
    EXPECT_GE(sut.saccades.size(), 5u);
  }
}

// --- Lips ----------------------------------------------------------------------------------

struct ClosureStats {
  int occurrences = 0;
  int closed = 0;
  double worst_gap_at_closure = -1e9;  // the widest gap at a closure frame
  double min_gap = 1e9;                // the deepest interpenetration anywhere
};

void measure_closures(std::span<const Phoneme> phonemes, const Animation& a,
                      const std::vector<float>& identity, ClosureStats& st) {
  for (uint32_t f = 0; f < a.frames; ++f) {
    for (double g : measured_gaps(*face_model(), identity, a.frame(f))) {
      st.min_gap = std::min(st.min_gap, g);
    }
  }
  for (const Phoneme& p : phonemes) {
    if (!phoneme_info(p.symbol).closure) continue;
    const uint32_t f = nearest_frame(articulation_centre_s(p));
    if (f >= a.frames) continue;
    const auto g = measured_gaps(*face_model(), identity, a.frame(f));
    const double widest = *std::max_element(g.begin(), g.end());
    ++st.occurrences;
    st.closed += widest < 1.0 ? 1 : 0;
    st.worst_gap_at_closure = std::max(st.worst_gap_at_closure, widest);
  }
}

TEST(Animation, ClosesTheLipsOnBilabialsInEspeakSpeech) {
  MT_REQUIRE_FACE_MODEL();
  const std::vector<std::string> sentences = {
      "Peter Piper picked a peck of pickled peppers.",
      "Bobby brought my mum a bumpy purple umbrella.",
      "Maybe the map in the lamp room will help Pam.",
      "A big brown bear bumped into the bamboo boat.",
      "Emma combed her hair, and the baby was impressed.",
  };
  const std::vector<std::string> voices = {
      "us-m1", "gb-f2", "sc-m2", "us-m6-fast", "test-rp-whisperf", "nyc-f5"};
  ClosureStats st;
  uint64_t seed = 100;
  for (std::size_t s = 0; s < sentences.size(); ++s) {
    for (std::size_t v = 0; v < 2; ++v) {
      const Utterance& u = utterance(sentences[s], voices[(2 * s + v) % voices.size()]);
      const std::vector<float> identity = random_identity(++seed);
      auto a = animator()->animate(u, identity, SpeakerStyle::random(seed), seed);
      ASSERT_TRUE(a.ok()) << a.error().to_string();
      measure_closures(u.phonemes, *a, identity, st);
    }
  }
  std::cout << "closures " << st.closed << "/" << st.occurrences << ", widest gap at closure "
            << st.worst_gap_at_closure << " mm, deepest gap " << st.min_gap << " mm\n";
  ASSERT_GE(st.occurrences, 60);
  EXPECT_GE(st.closed, 0.95 * st.occurrences);
  EXPECT_GE(st.min_gap, -3.0) << "lips pass through each other";
}

TEST(Animation, ClosesTheLipsOnBilabialsInEveryContext) {
  MT_REQUIRE_FACE_MODEL();
  // Short and long bilabials between open, rounded and spread vowels, at word edges, in
  // clusters, after a pause, for several people.
  const std::vector<Seg> segs = {
      {"_", 0.3},     {"b", 0.05},   {"A:", 0.18, 2}, {"p", 0.06}, {"A:", 0.12}, {"m", 0.05},
      {"aI", 0.2, 2}, {"b", 0.04},   {"u:", 0.15},    {"m", 0.07}, {"p", 0.07},  {"i:", 0.12},
      {"m", 0.04},    {"a", 0.2, 2}, {"_", 0.2},      {"p", 0.05}, {"O:", 0.14}, {"b", 0.045},
      {"aU", 0.2},    {"m", 0.12},   {"_", 0.3}};
  const std::vector<Phoneme> phonemes = phonemes_of(segs);
  const std::vector<float> audio = audio_for(phonemes);
  ClosureStats st;
  for (uint64_t seed = 1; seed <= 8; ++seed) {
    const std::vector<float> identity = random_identity(1000 + seed);
    const Animation a = animate_ok(phonemes, audio, identity, SpeakerStyle::random(seed), seed);
    measure_closures(phonemes, a, identity, st);
  }
  std::cout << "synthetic closures " << st.closed << "/" << st.occurrences << ", widest "
            << st.worst_gap_at_closure << " mm, deepest " << st.min_gap << " mm\n";
  EXPECT_EQ(st.closed, st.occurrences);
  EXPECT_GE(st.min_gap, -3.0);
}

TEST(Animation, LongPausesDoNotHideTheSpeechBetweenThem) {
  MT_REQUIRE_FACE_MODEL();
  const auto ph = phonemes_of({{"_", 8.0}, {"m", 0.08}, {"A:", 0.2, 2}, {"_", 8.0}});
  const Animation sut = animate_ok(ph, audio_for(ph), {}, SpeakerStyle{}, 1);
  const auto gap =
      measured_gaps(*face_model(), {}, sut.frame(nearest_frame(articulation_centre_s(ph[1]))));
  EXPECT_LT(*std::max_element(gap.begin(), gap.end()), 1.0);
  EXPECT_GT(track(sut, "jawOpen")[nearest_frame(articulation_centre_s(ph[2]))], 0.15f);
}

TEST(Animation, LipsNeverInterpenetrateOverAMonologue) {
  MT_REQUIRE_FACE_MODEL();
  const std::vector<Phoneme> phonemes = monologue(60.0, 3);
  const std::vector<float> audio = audio_for(phonemes);
  ClosureStats st;
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    const std::vector<float> identity = random_identity(2000 + seed);
    const Animation a = animate_ok(phonemes, audio, identity, SpeakerStyle::random(seed), seed);
    measure_closures(phonemes, a, identity, st);
  }
  std::cout << "monologue closures " << st.closed << "/" << st.occurrences << ", deepest "
            << st.min_gap << " mm\n";
  EXPECT_GE(st.closed, 0.95 * st.occurrences);
  EXPECT_GE(st.min_gap, -3.0);
}

TEST(Animation, LabiodentalsRaiseTheLowerLipToTheUpperTeeth) {
  MT_REQUIRE_FACE_MODEL();
  const std::vector<float> identity = random_identity(21);
  const uint32_t lower_lip = face_model()->landmarks()[66];
  auto lower_lip_y = [&](const Animation& a, uint32_t f) {
    std::vector<float> mesh(std::size_t{face_model()->vertex_count()} * 3);
    EXPECT_TRUE(face_model()->compose(identity, a.frame(f), mesh).ok());
    return mesh[std::size_t{lower_lip} * 3 + 1];
  };
  for (const char* fricative : {"f", "v"}) {
    const auto fa =
        phonemes_of({{"_", 0.3}, {"a", 0.16, 2}, {fricative, 0.1}, {"a", 0.16}, {"_", 0.3}});
    const auto sa = phonemes_of({{"_", 0.3}, {"a", 0.16, 2}, {"s", 0.1}, {"a", 0.16}, {"_", 0.3}});
    const Animation a_f = animate_ok(fa, audio_for(fa), identity, SpeakerStyle{}, 1);
    const Animation a_s = animate_ok(sa, audio_for(sa), identity, SpeakerStyle{}, 1);
    const uint32_t vowel = nearest_frame(articulation_centre_s(fa[1]));
    const uint32_t cons = nearest_frame(articulation_centre_s(fa[2]));
    const double roll = track(a_f, "mouthRollLower")[cons];
    const double y_f = lower_lip_y(a_f, cons), y_s = lower_lip_y(a_s, cons),
                 y_a = lower_lip_y(a_f, vowel);
    const auto gap = measured_gaps(*face_model(), identity, a_f.frame(cons));
    std::cout << fricative << ": rollLower " << roll << ", lower lip above /a/ by " << y_f - y_a
              << " mm, above /s/ by " << y_f - y_s << " mm, gap " << gap[1] << " mm\n";
    EXPECT_GT(roll, 0.3) << fricative;
    EXPECT_GT(y_f - y_a, 4.0) << "jaw nearly closed, lower lip up";
    EXPECT_GT(y_f - y_s, 1.0) << "higher than for a mere closed jaw";
    EXPECT_LT(gap[1], 2.5) << "lower lip up to the upper lip's edge (and the teeth behind it)";
    EXPECT_GE(*std::min_element(gap.begin(), gap.end()), -3.0);
  }
}

TEST(Animation, RoundingAnticipatesOverPrecedingConsonants) {
  MT_REQUIRE_FACE_MODEL();
  // /a s t u:/ against /a s t i:/: the lips round during /s t/ before /u:/.
  const auto stu =
      phonemes_of({{"_", 0.3}, {"a", 0.15}, {"s", 0.1}, {"t", 0.08}, {"u:", 0.2, 2}, {"_", 0.3}});
  const auto sti =
      phonemes_of({{"_", 0.3}, {"a", 0.15}, {"s", 0.1}, {"t", 0.08}, {"i:", 0.2, 2}, {"_", 0.3}});
  const ArticulatoryTrack r_u = articulate(stu, 40);
  const ArticulatoryTrack r_i = articulate(sti, 40);
  const uint32_t s_mid = nearest_frame(articulation_centre_s(stu[2]));
  const uint32_t t_mid = nearest_frame(articulation_centre_s(stu[3]));
  const uint32_t u_mid = nearest_frame(articulation_centre_s(stu[4]));
  const uint32_t a_mid = nearest_frame(articulation_centre_s(stu[1]));
  const float round_t = r_u.at(t_mid, Articulator::kRounding);
  const float round_s = r_u.at(s_mid, Articulator::kRounding);
  const float round_u = r_u.at(u_mid, Articulator::kRounding);
  std::cout << "rounding a " << r_u.at(a_mid, Articulator::kRounding) << ", s " << round_s << ", t "
            << round_t << ", u: " << round_u << " (before i: t "
            << r_i.at(t_mid, Articulator::kRounding) << ")\n";
  EXPECT_GT(round_t, 0.5f * round_u) << "rounded during /t/";
  EXPECT_GT(round_s, 0.25f * round_u) << "rounding begins during /s/";
  EXPECT_GT(round_t, r_i.at(t_mid, Articulator::kRounding) + 0.3f);
  EXPECT_GT(round_s, r_i.at(s_mid, Articulator::kRounding) + 0.15f);
  EXPECT_LT(r_u.at(a_mid, Articulator::kRounding), round_s) << "it rises towards /u:/";

  // The same in the weights, and in espeak speech: "a two" against "a tea".
  const Animation w_u = animate_ok(stu, audio_for(stu), {}, SpeakerStyle{}, 1);
  const Animation w_i = animate_ok(sti, audio_for(sti), {}, SpeakerStyle{}, 1);
  EXPECT_GT(track(w_u, "mouthPucker")[t_mid], track(w_i, "mouthPucker")[t_mid] + 0.2f);
  for (const char* voice : {"us-m1", "gb-f2"}) {
    const Utterance& two = utterance("a two", voice);
    const Utterance& tea = utterance("a tea", voice);
    auto t_centre = [](const Utterance& u) {
      for (const Phoneme& p : u.phonemes) {
        if (p.symbol == "t") return articulation_centre_s(p);
      }
      ADD_FAILURE() << "no /t/ in " << u.text << ": " << u.phoneme_string;
      return 0.0;
    };
    const Animation a_two = *animator()->animate(two, {}, SpeakerStyle{}, 1);
    const Animation a_tea = *animator()->animate(tea, {}, SpeakerStyle{}, 1);
    const float p_two = track(a_two, "mouthPucker")[nearest_frame(t_centre(two))];
    const float p_tea = track(a_tea, "mouthPucker")[nearest_frame(t_centre(tea))];
    std::cout << voice << ": pucker at /t/ of \"a two\" " << p_two << ", of \"a tea\" " << p_tea
              << "\n";
    EXPECT_GT(p_two, p_tea + 0.2f) << voice;
  }
}

// --- Jaw and loudness ----------------------------------------------------------------------

// Pearson r between jawOpen and the RMS envelope (50 ms windows at the frame times). The jaw
// follows the vowels' openness (open vowels are loud) and the loudness itself, but consonants
// with an open jaw (/h/, /l/), loud close vowels (/i:/, /I/) and whispered voices (frication
// as loud as vowels) keep r well below 1. Measured over all 25 voices of the bank × 3
// sentences × random styles: min 0.35 (whispered and test-sc-m8), mean 0.68; 0.28 at the
// weakest loudness coupling a style allows. So: every utterance > 0.3, the mean > 0.55.
TEST(Animation, JawOpeningFollowsTheAudioEnvelope) {
  MT_REQUIRE_FACE_MODEL();
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"The quick brown fox jumps over the lazy dog.", "us-m1"},
      {"Of all the places I have lived, the harbour town was loudest.", "gb-f2"},
      {"Nobody knows what the large orange car was doing there.", "sc-m2"},
      {"Father wanted a tall glass of water, not coffee.", "us-f2-slow"},
      {"How about another walk along the river tomorrow?", "test-rp-whisperf"},
  };
  uint64_t seed = 300;
  double sum = 0.0;
  for (const auto& [text, voice] : cases) {
    const Utterance& u = utterance(text, voice);
    ++seed;
    auto a = animator()->animate(u, random_identity(seed), SpeakerStyle::random(seed), seed);
    ASSERT_TRUE(a.ok());
    const std::vector<float> jaw = track(*a, "jawOpen");
    std::vector<double> x(a->frames), y(a->frames);
    for (uint32_t f = 0; f < a->frames; ++f) {
      const long c = std::lround(f * kFrameS * 16000.0);
      double acc = 0.0;
      long n = 0;
      for (long i = std::max(0l, c - 400); i < std::min<long>(u.audio.frames(), c + 400); ++i) {
        acc += double{u.audio.samples[i]} * u.audio.samples[i];
        ++n;
      }
      x[f] = jaw[f];
      y[f] = std::sqrt(acc / std::max(1l, n));
    }
    const double r = testing::pearson(x, y);
    std::cout << voice << " \"" << text << "\": r = " << r << "\n";
    EXPECT_GT(r, 0.3) << voice << ": " << text;
    sum += r;
  }
  EXPECT_GT(sum / static_cast<double>(cases.size()), 0.55);
}

TEST(Animation, OpenVowelsOpenTheJawMoreThanCloseOnes) {
  MT_REQUIRE_FACE_MODEL();
  const auto open = phonemes_of({{"_", 0.3}, {"h", 0.08}, {"A:", 0.25, 2}, {"_", 0.3}});
  const auto close = phonemes_of({{"_", 0.3}, {"h", 0.08}, {"i:", 0.25, 2}, {"_", 0.3}});
  const Animation a_open = animate_ok(open, audio_for(open), {}, SpeakerStyle{}, 1);
  const Animation a_close = animate_ok(close, audio_for(close), {}, SpeakerStyle{}, 1);
  const uint32_t f = nearest_frame(articulation_centre_s(open[2]));
  EXPECT_GT(track(a_open, "jawOpen")[f], 2.0f * track(a_close, "jawOpen")[f]);
  // Louder speech opens the jaw wider: the same syllable twice, the second at a third of the
  // level.
  const auto twice = phonemes_of({{"_", 0.3},
                                  {"h", 0.08},
                                  {"A:", 0.25, 2},
                                  {"_", 0.5},
                                  {"h", 0.08},
                                  {"A:", 0.25, 2},
                                  {"_", 0.3}});
  std::vector<float> audio = audio_for(twice);
  for (std::size_t i = static_cast<std::size_t>(twice[4].start_s * 16000); i < audio.size(); ++i) {
    audio[i] /= 3.0f;
  }
  const Animation a_twice = animate_ok(twice, audio, {}, SpeakerStyle{}, 1);
  const float loud = track(a_twice, "jawOpen")[nearest_frame(articulation_centre_s(twice[2]))];
  const float soft = track(a_twice, "jawOpen")[nearest_frame(articulation_centre_s(twice[5]))];
  EXPECT_LT(soft, 0.85f * loud);
}

// --- Style -----------------------------------------------------------------------------------

TEST(SpeakerStyle, RandomStylesAreValidDeterministicAndVaried) {
  for (uint64_t seed = 0; seed < 200; ++seed) {
    const SpeakerStyle sut = SpeakerStyle::random(seed);
    ASSERT_TRUE(sut.validate().ok()) << seed << ": " << sut.validate().error().to_string();
    EXPECT_EQ(sut.to_json(), SpeakerStyle::random(seed).to_json());
  }
  EXPECT_NE(SpeakerStyle::random(1).to_json(), SpeakerStyle::random(2).to_json());
  EXPECT_NE(SpeakerStyle::random(1).to_json().find("\"amplitude\":"), std::string::npos);
}

TEST(SpeakerStyle, ValidateNamesTheFieldOutOfRange) {
  SpeakerStyle sut;
  EXPECT_TRUE(sut.validate().ok());
  sut.amplitude = 2.0f;
  ASSERT_FALSE(sut.validate().ok());
  EXPECT_EQ(sut.validate().code(), Errc::kInvalidArgument);
  EXPECT_NE(sut.validate().error().message().find("amplitude"), std::string::npos);
  sut = SpeakerStyle{};
  sut.blink_rate_per_min = std::nanf("");
  EXPECT_FALSE(sut.validate().ok());
}

TEST(Animation, StyleScalesArticulationAndSidesDifferByAFewPercent) {
  MT_REQUIRE_FACE_MODEL();
  const auto ph = phonemes_of({{"_", 0.3}, {"h", 0.08}, {"i:", 0.3, 2}, {"A:", 0.3}, {"_", 0.3}});
  const auto audio = audio_for(ph);
  SpeakerStyle wide, narrow, lopsided;
  wide.amplitude = 1.25f;
  narrow.amplitude = 0.75f;
  lopsided.asymmetry = 0.05f;
  const Animation a_wide = animate_ok(ph, audio, {}, wide, 1);
  const Animation a_narrow = animate_ok(ph, audio, {}, narrow, 1);
  const Animation a_lop = animate_ok(ph, audio, {}, lopsided, 1);
  const uint32_t i_mid = nearest_frame(articulation_centre_s(ph[2]));
  const uint32_t a_mid = nearest_frame(articulation_centre_s(ph[3]));
  EXPECT_GT(track(a_wide, "jawOpen")[a_mid], 1.4f * track(a_narrow, "jawOpen")[a_mid]);
  EXPECT_GT(track(a_wide, "mouthStretch_L")[i_mid],
            1.4f * track(a_narrow, "mouthStretch_L")[i_mid]);
  const float l = track(a_lop, "mouthStretch_L")[i_mid], r = track(a_lop, "mouthStretch_R")[i_mid];
  ASSERT_GT(r, 0.0f);
  EXPECT_NEAR(l / r, 1.05 / 0.95, 0.01);
}

// --- Upper face ------------------------------------------------------------------------------

struct Person {
  SpeakerStyle style;
  Animation anim;
  std::vector<Phoneme> phonemes;
};

// Three minutes of speech for each of four people (shared by the upper-face tests).
const std::vector<Person>& people() {
  static const std::vector<Person> out = [] {
    std::vector<Person> v;
    for (uint64_t seed = 1; seed <= 4; ++seed) {
      Person p;
      p.style = SpeakerStyle::random(seed * 7919);
      p.phonemes = monologue(180.0, seed);
      p.anim = animate_ok(p.phonemes, audio_for(p.phonemes), random_identity(seed), p.style, seed);
      v.push_back(std::move(p));
    }
    return v;
  }();
  return out;
}

TEST(Animation, BlinkStatisticsAreInRange) {
  MT_REQUIRE_FACE_MODEL();
  int doubles = 0;
  for (const Person& p : people()) {
    const Animation& a = p.anim;
    const double minutes = a.frames * kFrameS / 60.0;
    const double rate = static_cast<double>(a.blinks.size()) / minutes;
    double mean_d = 0.0;
    for (const BlinkEvent& b : a.blinks) {
      EXPECT_GE(b.duration_s, 0.1);
      EXPECT_LE(b.duration_s, 0.3);
      mean_d += b.duration_s;
      doubles += b.second_of_double ? 1 : 0;
    }
    mean_d /= static_cast<double>(std::max<std::size_t>(1, a.blinks.size()));
    // In the weights: each blink closes the lids past half once; the eyes move together.
    const std::vector<float> l = track(a, "eyeBlink_L"), r = track(a, "eyeBlink_R");
    int closings = 0;
    float asym = 0.0f;
    for (uint32_t f = 0; f < a.frames; ++f) {
      if (l[f] >= 0.5f && (f == 0 || l[f - 1] < 0.5f)) ++closings;
      asym = std::max(asym, std::abs(l[f] - r[f]));
    }
    std::cout << "person: " << rate << " blinks/min (style " << p.style.blink_rate_per_min
              << "), mean duration " << mean_d << " s, max |L-R| " << asym << "\n";
    EXPECT_GE(rate, 10.0);
    EXPECT_LE(rate, 25.0);
    EXPECT_EQ(closings, static_cast<int>(a.blinks.size()));
    EXPECT_LT(asym, 0.1f);
  }
  EXPECT_GT(doubles, 0) << "sometimes a double blink";
}

TEST(Animation, BrowsMoveMoreAroundStressedSyllables) {
  MT_REQUIRE_FACE_MODEL();
  double near_sum = 0.0, far_sum = 0.0;
  long near_n = 0, far_n = 0;
  for (const Person& p : people()) {
    const Animation& a = p.anim;
    std::vector<int> label(a.frames, 0);  // 1 near a stressed vowel, 2 far from any
    std::fill(label.begin(), label.end(), 2);
    for (const Phoneme& ph : p.phonemes) {
      if (ph.stress != 2) continue;
      for (long f = std::lround((ph.start_s - 0.8) / kFrameS);
           f <= std::lround((ph.end_s + 0.8) / kFrameS); ++f) {
        if (f >= 0 && f < a.frames && label[f] == 2) label[f] = 0;
      }
    }
    for (const Phoneme& ph : p.phonemes) {
      if (ph.stress != 2) continue;
      for (long f = std::lround((ph.start_s - 0.1) / kFrameS);
           f <= std::lround((ph.end_s + 0.3) / kFrameS); ++f) {
        if (f >= 0 && f < a.frames) label[f] = 1;
      }
    }
    const std::vector<float> il = track(a, "browInnerUp_L"), ir = track(a, "browInnerUp_R");
    for (uint32_t f = 0; f < a.frames; ++f) {
      const double v = 0.5 * (il[f] + ir[f]);
      if (label[f] == 1) {
        near_sum += v;
        ++near_n;
      } else if (label[f] == 2) {
        far_sum += v;
        ++far_n;
      }
    }
  }
  ASSERT_GT(near_n, 100);
  ASSERT_GT(far_n, 100);
  const double near = near_sum / near_n, far = far_sum / far_n;
  std::cout << "browInnerUp near stressed vowels " << near << ", elsewhere " << far << "\n";
  EXPECT_GT(near, 1.5 * far);
}

TEST(Animation, BrowEventsMixStressLoudnessRandomAndFrowns) {
  MT_REQUIRE_FACE_MODEL();
  std::map<BrowEvent::Kind, int> kinds;
  for (const Person& p : people()) {
    for (const BrowEvent& b : p.anim.brows) {
      ++kinds[b.kind];
      EXPECT_GT(b.amount, 0.0f);
      if (b.kind == BrowEvent::Kind::kFrown) {
        EXPECT_LE(b.amount, 0.3f) << "frowns are small";
      }
    }
  }
  EXPECT_GT(kinds[BrowEvent::Kind::kStressRaise], 100);
  EXPECT_GT(kinds[BrowEvent::Kind::kRandomRaise], 5);
  EXPECT_GT(kinds[BrowEvent::Kind::kFrown], 2);
}

TEST(Animation, GazeFixatesAndJumpsInSaccades) {
  MT_REQUIRE_FACE_MODEL();
  for (const Person& p : people()) {
    const Animation& a = p.anim;
    const double minutes = a.frames * kFrameS / 60.0;
    const double rate = static_cast<double>(a.saccades.size()) / minutes;
    EXPECT_GT(rate, 25.0);
    EXPECT_LT(rate, 150.0);
    for (std::size_t i = 1; i < a.saccades.size(); ++i) {
      const double fixation =
          a.saccades[i].start_s - a.saccades[i - 1].start_s - a.saccades[i - 1].duration_s;
      EXPECT_GE(fixation, 0.3 - 1e-9);
      EXPECT_LE(fixation, 2.0 + 1e-9);
      EXPECT_LE(a.saccades[i].duration_s, 0.08);
    }
    // Horizontal gaze from the weights: out_L - in_L.
    const std::vector<float> out_l = track(a, "eyeLookOut_L"), in_l = track(a, "eyeLookIn_L");
    auto h = [&](uint32_t f) { return out_l[f] - in_l[f]; };
    std::vector<bool> moving(a.frames, false);
    int big = 0, seen = 0;
    for (const SaccadeEvent& s : a.saccades) {
      const long f0 = std::lround(std::floor(s.start_s / kFrameS));
      const long f1 = std::lround(std::ceil((s.start_s + s.duration_s) / kFrameS));
      if (f0 < 0 || f1 >= static_cast<long>(a.frames)) continue;
      for (long f = f0; f <= f1; ++f) moving[f] = true;
      if (std::abs(s.to_h - s.from_h) < 0.15f) continue;
      ++big;
      const float jump = h(f1) - h(f0);
      if (std::abs(jump - (s.to_h - s.from_h)) < 0.05f) ++seen;
    }
    EXPECT_GT(big, 10);
    EXPECT_EQ(seen, big) << "each saccade is a quick jump in the eyeLook weights";
    float drift = 0.0f;
    for (uint32_t f = 1; f < a.frames; ++f) {
      if (!moving[f] && !moving[f - 1]) drift = std::max(drift, std::abs(h(f) - h(f - 1)));
    }
    EXPECT_LT(drift, 0.01f) << "only a small drift during fixations";
  }
}

// --- Determinism, inputs, consistency, cost -------------------------------------------------

TEST(Animation, SameSeedGivesTheSameBytesAndAnotherSeedOthers) {
  MT_REQUIRE_FACE_MODEL();
  const Utterance& u = utterance("Peter Piper picked a peck of pickled peppers.", "us-m1");
  const std::vector<float> identity = random_identity(5);
  const SpeakerStyle style = SpeakerStyle::random(5);
  auto a = animator()->animate(u, identity, style, 42);
  auto b = animator()->animate(u, identity, style, 42);
  auto c = animator()->animate(u, identity, style, 43);
  ASSERT_TRUE(a.ok() && b.ok() && c.ok());
  ASSERT_EQ(a->weights.size(), b->weights.size());
  EXPECT_EQ(std::memcmp(a->weights.data(), b->weights.data(), a->weights.size() * sizeof(float)),
            0);
  ASSERT_EQ(a->weights.size(), c->weights.size());
  EXPECT_NE(std::memcmp(a->weights.data(), c->weights.data(), a->weights.size() * sizeof(float)),
            0);
}

TEST(Animation, RejectsMalformedInput) {
  MT_REQUIRE_FACE_MODEL();
  const auto ph = phonemes_of({{"_", 0.2}, {"a", 0.2}, {"_", 0.2}});
  const auto audio = audio_for(ph);
  const std::vector<float> short_identity(7, 0.0f);
  auto bad_id = animator()->animate(ph, audio, short_identity, SpeakerStyle{}, 1);
  ASSERT_FALSE(bad_id.ok());
  EXPECT_EQ(bad_id.error().code(), Errc::kInvalidArgument);

  std::vector<Phoneme> unordered = ph;
  std::swap(unordered[0], unordered[2]);
  auto bad_order = animator()->animate(unordered, audio, {}, SpeakerStyle{}, 1);
  ASSERT_FALSE(bad_order.ok());
  EXPECT_EQ(bad_order.error().code(), Errc::kInvalidArgument);

  Utterance stereo;
  stereo.audio.sample_rate = 16000;
  stereo.audio.channels = 2;
  stereo.audio.samples.assign(3200, 0.0f);
  auto bad_audio = animator()->animate(stereo, {}, SpeakerStyle{}, 1);
  ASSERT_FALSE(bad_audio.ok());
  EXPECT_EQ(bad_audio.error().code(), Errc::kInvalidArgument);

  SpeakerStyle wild;
  wild.smoothness = 9.0f;
  EXPECT_FALSE(animator()->animate(ph, audio, {}, wild, 1).ok());
}

TEST(Animation, LipGapsAgreeWithTheComposedMesh) {
  MT_REQUIRE_FACE_MODEL();
  const Utterance& u = utterance("Maybe the map in the lamp room will help Pam.", "gb-f2");
  const std::vector<float> identity = random_identity(77);
  auto a = animator()->animate(u, identity, SpeakerStyle::random(77), 77);
  ASSERT_TRUE(a.ok());
  std::vector<float> mesh(std::size_t{face_model()->vertex_count()} * 3);
  const auto& lm = face_model()->landmarks();
  for (uint32_t f = 0; f < a->frames; f += 7) {
    ASSERT_TRUE(face_model()->compose(identity, a->frame(f), mesh).ok());
    const auto sut = animator()->lip_gaps(identity, a->frame(f));
    const int pairs[3][2] = {{61, 67}, {62, 66}, {63, 65}};
    for (int i = 0; i < 3; ++i) {
      const double g =
          mesh[std::size_t{lm[pairs[i][0]]} * 3 + 1] - mesh[std::size_t{lm[pairs[i][1]]} * 3 + 1];
      EXPECT_NEAR(sut[i], g, 2e-3) << "frame " << f << " pair " << i;
    }
  }
}

}  // namespace
}  // namespace mt::talker
