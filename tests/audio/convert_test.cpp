#include <gtest/gtest.h>

#include "audio_test_util.h"
#include "mt/hal/audio_convert.h"

namespace mt::hal {
namespace {

TEST(ToFloat, ScalesEachFormatToUnitRange) {
  const int16_t s16[] = {-32768, 0, 16384};
  const int32_t s32[] = {INT32_MIN, 0, 1 << 30};
  const float f32[] = {-2.0f, 0.5f, std::numeric_limits<float>::quiet_NaN()};
  float out[3];
  to_float(SampleFormat::kS16, s16, 3, out);
  EXPECT_FLOAT_EQ(out[0], -1.0f);
  EXPECT_FLOAT_EQ(out[2], 0.5f);
  to_float(SampleFormat::kS32, s32, 3, out);
  EXPECT_FLOAT_EQ(out[0], -1.0f);
  EXPECT_FLOAT_EQ(out[2], 0.5f);
  to_float(SampleFormat::kFloat32, f32, 3, out);
  EXPECT_FLOAT_EQ(out[0], -1.0f);  // clamped
  EXPECT_FLOAT_EQ(out[1], 0.5f);
  EXPECT_FLOAT_EQ(out[2], 0.0f);  // NaN becomes silence
}

TEST(Downmix, AveragesChannels) {
  const float in[] = {1.0f, 0.0f, 0.5f, -0.5f};
  float out[2];
  downmix(in, 2, 2, 1, out);
  EXPECT_FLOAT_EQ(out[0], 0.5f);
  EXPECT_FLOAT_EQ(out[1], 0.0f);
}

TEST(CaptureConverter, RejectsUpMixing) {
  auto sut = CaptureConverter::create(16000, 1, 16000, 2);
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotSupported);
}

TEST(CaptureConverter, ResamplesBlocksKeepingLengthAndTime) {
  auto sut = CaptureConverter::create(48000, 1, 16000, 1);
  ASSERT_TRUE(sut.ok());
  auto in = testing::tone(1000, 48000, 48000);
  for (std::size_t off = 0; off < in.size(); off += 480) {
    ASSERT_TRUE((*sut)->push(in.data() + off, 480, static_cast<int64_t>(off) * kNsPerSec / 48000).ok());
  }
  std::vector<float> out(32000);
  int64_t t = -1;
  uint64_t pos = 99;
  const std::size_t n = (*sut)->pull(out, &t, &pos);
  // Minus what the linear-phase filter still holds: about 21 ms at 48 -> 16 kHz.
  EXPECT_NEAR(static_cast<double>(n), 16000 - 340, 60);
  EXPECT_EQ(pos, 0u);
  EXPECT_NEAR(static_cast<double>(t), 0, 1e6);
  out.resize(n);
  std::vector<float> steady(out.begin() + 500, out.end());
  EXPECT_NEAR(testing::zero_crossing_hz(steady, 16000), 1000, 5);
}

TEST(CaptureConverter, ADiscontinuityMovesThePositionByTheLostTime) {
  auto sut = CaptureConverter::create(16000, 2, 16000, 1);
  ASSERT_TRUE(sut.ok());
  std::vector<float> block(320, 0.1f);
  ASSERT_TRUE((*sut)->push(block.data(), 160, 0).ok());
  std::vector<float> out(160);
  uint64_t pos = 0;
  ASSERT_EQ((*sut)->pull(out, nullptr, &pos), 160u);
  EXPECT_EQ((*sut)->discontinuity(1600), 1600u);
  ASSERT_TRUE((*sut)->push(block.data(), 160, 110 * kNsPerMs).ok());
  int64_t t = 0;
  ASSERT_EQ((*sut)->pull(out, &t, &pos), 160u);
  EXPECT_EQ(pos, 160u + 1600u);
  EXPECT_EQ(t, 110 * kNsPerMs);
}

}  // namespace
}  // namespace mt::hal
