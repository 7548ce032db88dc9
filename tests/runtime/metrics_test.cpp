// mt::metrics' measures of a mouth against the sound (no libtorch; the evaluation metrics
// proper are tested through `meshtalk eval`, which must equal training/eval.py).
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

}  // namespace
}  // namespace mt::inference
