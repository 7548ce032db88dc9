// mt::metrics' measures of a mouth against the sound (no libtorch; the evaluation metrics
// proper are tested through `meshtalk-lab eval`, which must equal training/eval.py).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <numbers>
#include <vector>

#include "mt/inference/metrics.h"

namespace mt::inference {
namespace {

TEST(MouthOpening, IsTheDistanceBetweenTheInnerLipLandmarks) {
  std::array<uint32_t, 68> lm{};
  lm[62] = 1;
  lm[66] = 3;
  std::vector<float> mesh(4 * 3, 0.0f);
  mesh[3 * 1 + 1] = 5.0f;   // upper lip at y = 5
  mesh[3 * 3 + 1] = 1.0f;   // lower at y = 1, 3 mm forward
  mesh[3 * 3 + 2] = 3.0f;
  EXPECT_DOUBLE_EQ(mouth_opening(mesh, lm), 5.0);
}

TEST(Loudness, IsTheRmsInDecibelsOfEachFramesWindow) {
  // 1 s of a 0.5-amplitude sine, then 1 s of silence, 30 frames a second.
  std::vector<float> audio(32000, 0.0f);
  for (size_t i = 0; i < 16000; ++i)
    audio[i] = 0.5f * static_cast<float>(std::sin(2 * std::numbers::pi * 440.0 * i / 16000.0));
  const auto db = loudness_db(audio, 16000, 30, 60);
  ASSERT_EQ(db.size(), 60u);
  const double want = 20 * std::log10(0.5 / std::sqrt(2.0));  // -9.03 dB
  for (int t = 1; t < 29; ++t) EXPECT_NEAR(db[static_cast<size_t>(t)], want, 0.05) << t;
  for (int t = 31; t < 60; ++t) EXPECT_EQ(db[static_cast<size_t>(t)], -100.0) << t;
  // Frame 0's window starts at the first sample (half of it is before the audio).
  EXPECT_NEAR(db[0], want, 0.1);
  // Past the end of the audio: silence, not a read out of bounds.
  EXPECT_EQ(loudness_db(audio, 16000, 30, 70).back(), -100.0);
}

TEST(MouthFollowsSound, SplitsSpeechFromSilenceAndCorrelates) {
  std::vector<double> loud, open;
  for (int i = 0; i < 100; ++i) {
    const bool speech = (i / 10) % 2 == 0;
    loud.push_back(speech ? -10.0 - (i % 3) : -70.0);
    open.push_back(speech ? 12.0 + (i % 3) : 2.0);
  }
  loud[55] = -35.0;  // neither speech (within 20 dB of the top) nor silence (40 dB below)
  const MouthFollowsSound r = mouth_follows_sound(open, loud);
  EXPECT_EQ(r.speech_frames, 50);
  EXPECT_EQ(r.silence_frames, 49);
  EXPECT_GT(r.open_speech_mm, 12.0);
  EXPECT_LT(r.open_speech_mm, 14.0);
  EXPECT_DOUBLE_EQ(r.open_silence_mm, 2.0);
  EXPECT_GT(r.correlation, 0.9);
  // A mouth that closes when the sound starts correlates negatively.
  std::vector<double> shut(open.size());
  for (size_t i = 0; i < shut.size(); ++i) shut[i] = 16.0 - open[i];
  EXPECT_LT(mouth_follows_sound(shut, loud).correlation, -0.9);
  // A frozen mouth: no correlation, and nothing to divide by zero.
  EXPECT_EQ(mouth_follows_sound(std::vector<double>(100, 3.0), loud).correlation, 0.0);
  EXPECT_EQ(mouth_follows_sound({}, {}).speech_frames, 0);
}

// ---- lips on aligned phones (meshtalk-lab eval-real) ----

TEST(LipShape, MeasuresTheSmallestInnerGapTheCentreOpeningAndTheCornerDistance) {
  std::array<uint32_t, 68> lm{};
  // Landmarks 61..63 (upper inner lip) at vertices 1..3, 67..65 (lower) at 4..6, corners 48
  // and 54 at 7 and 8.
  lm[61] = 1, lm[62] = 2, lm[63] = 3, lm[67] = 4, lm[66] = 5, lm[65] = 6, lm[48] = 7, lm[54] = 8;
  std::vector<float> mesh(9 * 3, 0.0f);
  const auto y = [&](uint32_t v, float value) { mesh[3 * v + 1] = value; };
  y(1, 5), y(2, 6), y(3, 5);  // upper lip
  y(4, 2), y(5, 0), y(6, 3);  // lower lip: the right pair (63-65) is the closest, 2 mm
  mesh[3 * 7] = -25.0f, mesh[3 * 8] = 24.0f;
  const LipShape sut = lip_shape(mesh, lm);
  EXPECT_DOUBLE_EQ(sut.gap_mm, 2.0);
  EXPECT_DOUBLE_EQ(sut.opening_mm, 6.0);
  EXPECT_DOUBLE_EQ(sut.width_mm, 49.0);
}

// A one-second utterance at 30 fps: "b aa m iy uw f" with silence around, each phone 0.1 s.
std::vector<PhoneSpan> test_phones() {
  return {{"sil", 0.0, 0.2}, {"b", 0.2, 0.3}, {"aa", 0.3, 0.4}, {"m", 0.4, 0.5},
          {"iy", 0.5, 0.6}, {"uw", 0.6, 0.7}, {"f", 0.7, 0.8}, {"sil", 0.8, 1.0}};
}

// Lips that follow the phones: shut (0.2 mm) on /b m/, 1 mm on /f/, 9 mm open on /aa/, 4 mm
// elsewhere; 40 mm wide on /uw/, 55 mm on /iy/, 50 mm otherwise.
std::vector<LipShape> articulating_face(const std::vector<PhoneSpan>& phones, int fps, int frames) {
  std::vector<LipShape> out;
  for (int t = 0; t < frames; ++t) {
    const double time = static_cast<double>(t) / fps;
    std::string ph = "sil";
    for (const auto& p : phones)
      if (time >= p.start_s - 1e-9 && time < p.end_s - 1e-9) ph = p.phone;
    LipShape s{4.0, 4.0, 50.0};
    if (ph == "b" || ph == "m") s.gap_mm = s.opening_mm = 0.2;
    if (ph == "f") s.gap_mm = s.opening_mm = 1.0;
    if (ph == "aa") s.gap_mm = s.opening_mm = 9.0;
    if (ph == "uw") s.width_mm = 40.0;
    if (ph == "iy") s.width_mm = 55.0;
    out.push_back(s);
  }
  return out;
}

TEST(LipCheck, LipsThatCloseOnEveryBilabialScoreOneHundredPercent) {
  const auto phones = test_phones();
  const auto frames = articulating_face(phones, 30, 30);
  const LipCheck sut = lip_check(frames, 30, phones);
  EXPECT_EQ(sut.frames, 30);
  EXPECT_EQ(sut.phones, 6);
  EXPECT_EQ(sut.bilabials, 2);
  EXPECT_EQ(sut.closed, 2);
  ASSERT_TRUE(sut.closure_rate && sut.gap_median_mm && sut.open_vowel_mm && sut.contrast_mm);
  EXPECT_DOUBLE_EQ(*sut.closure_rate, 1.0);
  EXPECT_DOUBLE_EQ(*sut.low_gap_rate, 1.0);
  EXPECT_DOUBLE_EQ(*sut.gap_median_mm, 0.2);
  EXPECT_DOUBLE_EQ(*sut.open_vowel_mm, 9.0);
  EXPECT_DOUBLE_EQ(*sut.contrast_mm, 8.8);
  ASSERT_TRUE(sut.rounded_width_mm && sut.spread_width_mm && sut.rounding_ratio);
  EXPECT_DOUBLE_EQ(*sut.rounded_width_mm, 40.0);
  EXPECT_DOUBLE_EQ(*sut.spread_width_mm, 55.0);
  EXPECT_DOUBLE_EQ(*sut.rounding_ratio, 40.0 / 55.0);
  ASSERT_TRUE(sut.fv_gap_mm && sut.fv_open_ratio);
  EXPECT_DOUBLE_EQ(*sut.fv_gap_mm, 1.0);
  EXPECT_DOUBLE_EQ(*sut.fv_open_ratio, 1.0 / 9.0);
}

// The ICT neutral mouth is shut (0.8 mm): a face that never moves has a small gap on every
// bilabial, but it never closes them, because it never opens.
TEST(LipCheck, AFaceThatNeverMovesClosesNoBilabial) {
  const std::vector<LipShape> frames(30, LipShape{0.8, 0.8, 50.0});
  const LipCheck sut = lip_check(frames, 30, test_phones());
  EXPECT_EQ(sut.bilabials, 2);
  EXPECT_EQ(sut.closed, 0);
  ASSERT_TRUE(sut.closure_rate && sut.contrast_mm);
  EXPECT_DOUBLE_EQ(*sut.closure_rate, 0.0);
  EXPECT_DOUBLE_EQ(*sut.low_gap_rate, 1.0);  // the plain threshold alone cannot tell
  EXPECT_NEAR(*sut.contrast_mm, 0.0, 1e-9);
  EXPECT_DOUBLE_EQ(*sut.rounding_ratio, 1.0);
}

TEST(LipCheck, AClosureCountsWithinOneFrameOfThePhoneAndNoFurther) {
  const std::vector<PhoneSpan> phones = {{"aa", 0.0, 0.3}, {"p", 0.3, 0.4}, {"aa", 0.4, 0.7}};
  // The /p/ covers frames 9..11 (0.30..0.367 s). Open everywhere but one closed frame.
  const auto with_closure_at = [](int frame) {
    std::vector<LipShape> f(21, LipShape{8.0, 8.0, 50.0});
    f[static_cast<size_t>(frame)].gap_mm = 1.5;  // the threshold itself counts
    return f;
  };
  EXPECT_EQ(lip_check(with_closure_at(10), 30, phones).closed, 1);
  EXPECT_EQ(lip_check(with_closure_at(8), 30, phones).closed, 1);   // a frame early
  EXPECT_EQ(lip_check(with_closure_at(12), 30, phones).closed, 1);  // a frame late
  EXPECT_EQ(lip_check(with_closure_at(7), 30, phones).closed, 0);
  EXPECT_EQ(lip_check(with_closure_at(13), 30, phones).closed, 0);
  // Half-shut lips that never touch: a median gap, no closure.
  const LipCheck near = lip_check(std::vector<LipShape>(21, LipShape{1.6, 8.0, 50.0}), 30, phones);
  EXPECT_EQ(near.closed, 0);
  EXPECT_DOUBLE_EQ(*near.gap_median_mm, 1.6);
}

TEST(LipCheck, APhoneShorterThanAFrameIsMeasuredOnTheNearestFrame) {
  // 20 ms /b/ between frames 3 (0.1 s) and 4 (0.133 s): nearest to its middle, 0.12 s, is 4.
  const std::vector<PhoneSpan> phones = {{"aa", 0.0, 0.11}, {"b", 0.11, 0.13}, {"aa", 0.13, 0.4}};
  std::vector<LipShape> f(12, LipShape{8.0, 8.0, 50.0});
  f[6].gap_mm = 0.5;  // two frames after: outside ±1
  EXPECT_EQ(lip_check(f, 30, phones).closed, 0);
  f[5].gap_mm = 0.5;  // frame 4 + 1
  EXPECT_EQ(lip_check(f, 30, phones).closed, 1);
}

TEST(LipCheck, PhonesPastTheLastFrameAreNotCounted) {
  const auto phones = test_phones();
  const auto frames = articulating_face(phones, 30, 12);  // 0.4 s: sil, b, aa
  const LipCheck sut = lip_check(frames, 30, phones);
  EXPECT_EQ(sut.phones, 2);
  EXPECT_EQ(sut.bilabials, 1);
  EXPECT_FALSE(sut.rounded_width_mm.has_value());
  EXPECT_FALSE(sut.rounding_ratio.has_value());
}

TEST(LipCheckAccumulator, PoolsThePhonesOfEveryRecording) {
  const auto phones = test_phones();
  LipCheckAccumulator sut;
  sut.add(articulating_face(phones, 30, 30), 30, phones);             // closes both
  sut.add(std::vector<LipShape>(30, LipShape{3.0, 3.0, 50.0}), 30, phones);  // closes neither
  sut.add(std::vector<LipShape>(30, LipShape{2.0, 2.0, 50.0}), 30, phones);  // nor these
  const LipCheck r = sut.result();
  EXPECT_EQ(r.frames, 90);
  EXPECT_EQ(r.bilabials, 6);
  EXPECT_EQ(r.closed, 2);
  EXPECT_DOUBLE_EQ(*r.closure_rate, 2.0 / 6.0);
  EXPECT_DOUBLE_EQ(*r.gap_median_mm, 2.0);  // of 0.2, 0.2, 2, 2, 3, 3
  EXPECT_DOUBLE_EQ(*r.open_vowel_mm, (9.0 + 3.0 + 2.0) / 3.0);
  EXPECT_FALSE(LipCheckAccumulator().result().closure_rate.has_value());
}

}  // namespace
}  // namespace mt::inference
