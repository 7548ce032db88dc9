// The ALSA back end through the real alsa-lib, without a sound card: capture PCMs of type
// `file` reading raw files, defined in a configuration file the test writes.
#include <gtest/gtest.h>

#include <filesystem>

#include "audio_test_util.h"
#include "mt/hal/alsa_source.h"

namespace mt::hal {
namespace {

using mt::testing::TempDir;

class AlsaSourceTest : public ::testing::Test {
 protected:
  AlsaOptions options(const std::string& pcm = "mic") {
    AlsaOptions o;
    o.pcm = pcm;
    o.config_file = dir_.file("asound.conf");
    return o;
  }
  void make_mic(const std::vector<float>& samples, const std::string& format) {
    testing::write_raw(dir_.file("in.raw"), samples, format);
    testing::write_alsa_config(dir_.file("asound.conf"), "mic", dir_.file("in.raw"));
  }
  TempDir dir_;
};

class AlsaFormats : public AlsaSourceTest, public ::testing::WithParamInterface<SampleFormat> {};

TEST_P(AlsaFormats, NegotiatesTheFormatAndDeliversTheExactSamples) {
  std::vector<float> ramp(3200);
  for (std::size_t i = 0; i < ramp.size(); ++i) ramp[i] = (static_cast<float>(i % 200) - 100) / 128;
  make_mic(ramp, sample_format_name(GetParam()));
  AlsaOptions o = options();
  o.formats = {GetParam()};
  AlsaSource sut(o);
  ASSERT_TRUE(sut.open(AudioConfig{}).ok());
  EXPECT_EQ(sut.device_format().format, GetParam());
  auto got = testing::capture(sut, 3200);
  ASSERT_GE(got.samples.size(), 3200u);
  for (std::size_t i = 0; i < 3200; ++i) ASSERT_NEAR(got.samples[i], ramp[i], 1e-4) << i;
}

INSTANTIATE_TEST_SUITE_P(S16S32Float, AlsaFormats,
                         ::testing::Values(SampleFormat::kS16, SampleFormat::kS32,
                                           SampleFormat::kFloat32));

TEST_F(AlsaSourceTest, ResamplesAndDownMixesA48kStereoDevice) {
  make_mic(testing::tone(440, 48000, 48000 * 2, 2), "s16");
  AlsaOptions o = options();
  o.device_rate = 48000;
  o.device_channels = 2;
  AlsaSource sut(o);
  ASSERT_TRUE(sut.open(AudioConfig{}).ok());
  EXPECT_EQ(sut.device_format().rate, 48000);
  EXPECT_EQ(sut.device_format().channels, 2);
  auto got = testing::capture(sut, 24000);
  ASSERT_GE(got.samples.size(), 24000u);
  std::vector<float> steady(got.samples.begin() + 1600, got.samples.begin() + 24000);
  EXPECT_NEAR(testing::zero_crossing_hz(steady, 16000), 440, 3);
  EXPECT_NEAR(testing::rms(steady), 0.5 / std::sqrt(2.0), 0.02);
}

TEST_F(AlsaSourceTest, TheNullPcmCapturesSilence) {
  make_mic({}, "s16");
  AlsaSource sut(options("silent"));
  ASSERT_TRUE(sut.open(AudioConfig{}).ok());
  auto got = testing::capture(sut, 1600);
  ASSERT_GE(got.samples.size(), 1600u);
  EXPECT_EQ(testing::rms(got.samples), 0.0);
}

TEST_F(AlsaSourceTest, AMissingDeviceIsAClearError) {
  make_mic({}, "s16");
  AlsaSource sut(options("hw:7,0"));
  Status s = sut.open(AudioConfig{});
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Errc::kNotFound);
  EXPECT_NE(s.error().message().find("'hw:7,0'"), std::string::npos) << s.error().message();
  EXPECT_EQ(sut.state(), AudioState::kClosed);
}

TEST_F(AlsaSourceTest, AMissingConfigurationFileIsNamed) {
  AlsaOptions o = options();
  o.config_file = dir_.file("nowhere.conf");
  AlsaSource sut(o);
  Status s = sut.open(AudioConfig{});
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Errc::kNotFound);
  EXPECT_NE(s.error().message().find("nowhere.conf"), std::string::npos);
}

TEST_F(AlsaSourceTest, ABrokenConfigurationFileIsBadFormat) {
  std::ofstream(dir_.file("asound.conf")) << "pcm.mic { type file ";
  AlsaSource sut(options());
  Status s = sut.open(AudioConfig{});
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Errc::kBadFormat);
}

TEST_F(AlsaSourceTest, UpMixingIsNotSupported) {
  make_mic(std::vector<float>(1600), "s16");
  AlsaOptions o = options();
  o.device_channels = 1;
  AlsaSource sut(o);
  AudioConfig stereo;
  stereo.channels = 2;
  // The file plugin accepts any channel count, so ask for mono on the device side explicitly.
  Status s = sut.open(stereo);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Errc::kNotSupported);
}

// A name the configuration does not define never appears, unlike an unplugged headset:
// `alsa:nonexistent` used to be retried forever (issue 21, item 6).
TEST_F(AlsaSourceTest, ANameTheConfigurationDoesNotDefineIsRefusedAtOnceEvenWhenWaiting) {
  make_mic(std::vector<float>(1600), "s16");
  AlsaOptions o = options("nonexistent");
  o.wait_for_device = true;
  AlsaSource sut(o);
  const int64_t t0 = monotonic_now_ns();
  Status s = sut.open(AudioConfig{});
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Errc::kNotFound);
  EXPECT_NE(s.error().message().find("no such ALSA device 'nonexistent'"), std::string::npos)
      << s.error().message();
  EXPECT_NE(s.error().message().find(dir_.file("asound.conf")), std::string::npos);
  EXPECT_LT(monotonic_now_ns() - t0, kNsPerSec);
}

TEST_F(AlsaSourceTest, AnAbsentMicrophoneIsReopenedWithBackoffWhenItAppears) {
  // The PCM's infile does not exist yet: opening it fails as an unplugged device would.
  testing::write_alsa_config(dir_.file("asound.conf"), "mic", dir_.file("in.raw"));
  AlsaOptions o = options();
  o.wait_for_device = true;
  o.reopen_initial_ns = 20 * kNsPerMs;
  AlsaSource sut(o);
  ASSERT_TRUE(sut.open(AudioConfig{}).ok());
  EXPECT_EQ(sut.state(), AudioState::kUnavailable);
  std::vector<float> buf(160);
  const int64_t t0 = monotonic_now_ns();
  auto r = sut.read(buf, 100 * kNsPerMs);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code(), Errc::kDeviceGone);
  EXPECT_NE(r.error().message().find("microphone unavailable"), std::string::npos);
  EXPECT_GE(monotonic_now_ns() - t0, 90 * kNsPerMs);  // waited out the timeout, not forever
  EXPECT_GE(sut.reopen_attempts(), 2u);
  EXPECT_LE(sut.reopen_attempts(), 4u);  // 20, 40, 80 ms apart: backoff, not a busy loop

  testing::write_raw(dir_.file("in.raw"), std::vector<float>(16000, 0.25f), "s16");
  auto back = sut.read(buf, 2 * kNsPerSec);
  ASSERT_TRUE(back.ok()) << back.error().to_string();
  EXPECT_EQ(sut.state(), AudioState::kRunning);
  EXPECT_NEAR(buf[0], 0.25f, 1e-3);
}

TEST_F(AlsaSourceTest, WithoutWaitingAnAbsentMicrophoneFailsOpen) {
  testing::write_alsa_config(dir_.file("asound.conf"), "mic", dir_.file("in.raw"));
  AlsaSource sut(options());
  Status s = sut.open(AudioConfig{});
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Errc::kNotFound);
  EXPECT_NE(s.error().message().find("'mic'"), std::string::npos);
}

}  // namespace
}  // namespace mt::hal
