// The simulated microphone beyond the shared contract: pacing on an injected clock, overruns
// of a late reader, end of stream and looping, audio files of every encoding, signals.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fstream>

#include "audio_test_util.h"
#include "mt/sim/sim_audio_source.h"

namespace mt::sim {
namespace {

using hal::AudioConfig;
using hal::AudioState;
using mt::testing::TempDir;

TEST(SimAudioSource, AMinuteOfAudioPlaysInUnderASecondOnASimulatedClock) {
  SimulatedClock clock(SimulatedClock::Mode::kFastForward, 0);
  auto sut = SimAudioSource::from_signal(make_babble(3), {.clock = &clock});
  ASSERT_TRUE(sut->open(AudioConfig{}).ok());
  const int64_t wall0 = monotonic_now_ns();
  auto got = mt::testing::capture(*sut, 16000 * 60);
  EXPECT_LT(monotonic_now_ns() - wall0, kNsPerSec);
  ASSERT_TRUE(got.last.ok());
  EXPECT_EQ(got.overruns, 0);
  EXPECT_EQ(clock.now_ns(), 60 * kNsPerSec);  // simulated time advanced exactly a minute
}

TEST(SimAudioSource, BlocksArePeriodsStampedWithTheirStart) {
  SimulatedClock clock(SimulatedClock::Mode::kFastForward, 5 * kNsPerSec);
  auto sut = SimAudioSource::from_signal(make_sine(100), {.clock = &clock});
  ASSERT_TRUE(sut->open(AudioConfig{}).ok());
  std::vector<float> buf(1600);
  for (int k = 0; k < 5; ++k) {
    auto r = sut->read(buf, kNsPerSec);
    ASSERT_TRUE(r.ok());
    EXPECT_EQ(r->frames, 160u);
    EXPECT_EQ(r->position, 160u * k);
    EXPECT_EQ(r->capture_ns, 5 * kNsPerSec + k * 10 * kNsPerMs);
    EXPECT_EQ(clock.now_ns(), 5 * kNsPerSec + (k + 1) * 10 * kNsPerMs);  // ready at period end
  }
}

TEST(SimAudioSource, ALateReaderOverrunsAndLosesWhatWasCaptured) {
  SimulatedClock clock(SimulatedClock::Mode::kFastForward, 0);
  auto sut = SimAudioSource::from_signal(make_sine(100), {.clock = &clock});
  ASSERT_TRUE(sut->open(AudioConfig{}).ok());  // buffer: 4 periods = 40 ms
  std::vector<float> buf(160);
  ASSERT_TRUE(sut->read(buf, kNsPerSec).ok());
  clock.advance(kNsPerSec);  // the reader sleeps for a second
  auto r = sut->read(buf, kNsPerSec);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code(), Errc::kOverrun);
  EXPECT_EQ(sut->lost_frames(), 16000u);
  auto next = sut->read(buf, kNsPerSec);
  ASSERT_TRUE(next.ok());
  EXPECT_EQ(next->position, 160u + 16000u);  // the gap shows in the positions
}

TEST(SimAudioSource, ReadTimesOutBeforeThePeriodCompletes) {
  SimulatedClock clock(SimulatedClock::Mode::kFastForward, 0);
  auto sut = SimAudioSource::from_signal(make_silence(), {.clock = &clock});
  ASSERT_TRUE(sut->open(AudioConfig{}).ok());
  std::vector<float> buf(160);
  auto r = sut->read(buf, 4 * kNsPerMs);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code(), Errc::kTimeout);
  EXPECT_EQ(clock.now_ns(), 4 * kNsPerMs);
}

TEST(SimAudioSource, PacesInRealTimeOnTheMonotonicClock) {
  auto sut = SimAudioSource::from_signal(make_silence());
  ASSERT_TRUE(sut->open(AudioConfig{}).ok());
  const int64_t t0 = monotonic_now_ns();
  auto got = mt::testing::capture(*sut, 1600);  // 100 ms
  const int64_t dt = monotonic_now_ns() - t0;
  EXPECT_GE(dt, 90 * kNsPerMs);
  EXPECT_LT(dt, 500 * kNsPerMs);
}

TEST(SimAudioSource, AFileWithoutLoopEndsAfterItsLastPartialPeriod) {
  SimulatedClock clock;
  AudioClip clip{16000, 1, std::vector<float>(1000, 0.25f)};
  auto sut = SimAudioSource::from_clip(clip, "clip", {.clock = &clock});
  ASSERT_TRUE(sut->open(AudioConfig{}).ok());
  auto got = mt::testing::capture(*sut, 5000);
  EXPECT_EQ(got.samples.size(), 1000u);
  EXPECT_EQ(got.blocks.back().frames, 40u);  // 1000 = 6 × 160 + 40
  ASSERT_FALSE(got.last.ok());
  EXPECT_EQ(got.last.code(), Errc::kEndOfStream);
  EXPECT_EQ(sut->state(), AudioState::kEnded);
}

TEST(SimAudioSource, ALoopingFileStartsOverWithoutAGap) {
  SimulatedClock clock;
  std::vector<float> ramp(500);
  for (std::size_t i = 0; i < ramp.size(); ++i) ramp[i] = static_cast<float>(i) / 1000.0f;
  auto sut = SimAudioSource::from_clip({16000, 1, ramp}, "ramp", {.clock = &clock, .loop = true});
  ASSERT_TRUE(sut->open(AudioConfig{}).ok());
  auto got = mt::testing::capture(*sut, 1600);
  ASSERT_GE(got.samples.size(), 1600u);
  for (std::size_t i = 0; i < 1600; ++i) ASSERT_FLOAT_EQ(got.samples[i], ramp[i % 500]) << i;
}

class WavEncodings : public ::testing::TestWithParam<WavEncoding> {};

TEST_P(WavEncodings, ReplaysAnyEncodingRateAndChannelCountAt16kMono) {
  TempDir dir;
  const std::string path = dir.file("in.wav");
  ASSERT_TRUE(
      write_wav(path, {44100, 3, mt::testing::tone(300, 44100, 44100, 3)}, GetParam()).ok());
  SimulatedClock clock;
  auto sut = SimAudioSource::from_file(path, {.clock = &clock});
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  ASSERT_TRUE((*sut)->open(AudioConfig{}).ok());
  EXPECT_EQ((*sut)->clip_frames(), 16000u);
  auto got = mt::testing::capture(**sut, 16000);
  std::vector<float> steady(got.samples.begin() + 800, got.samples.end() - 800);
  EXPECT_NEAR(mt::testing::zero_crossing_hz(steady, 16000), 300, 3);
  EXPECT_NEAR(mt::testing::rms(steady), 0.5 / std::sqrt(2.0), 0.01);
}

INSTANTIATE_TEST_SUITE_P(AllEncodings, WavEncodings,
                         ::testing::Values(WavEncoding::kPcm16, WavEncoding::kPcm24,
                                           WavEncoding::kPcm32, WavEncoding::kFloat32));

TEST(SimAudioSource, AMissingFileIsNamedInTheError) {
  auto sut = SimAudioSource::from_file("/nonexistent/speech.wav");
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("/nonexistent/speech.wav"), std::string::npos);
}

TEST(SimAudioSource, AFileThatIsNotAudioIsBadFormat) {
  TempDir dir;
  std::ofstream(dir.file("junk.wav")) << "this is not a RIFF file";
  auto sut = SimAudioSource::from_file(dir.file("junk.wav"));
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kBadFormat);
  EXPECT_NE(sut.error().message().find("junk.wav"), std::string::npos);
}

// A 1 Hz file failed later with "soxr_process made no progress" (issue 21: a message that
// names the wrong cause).
TEST(SimAudioSource, AFileRateOutsideTheAllowedRangeIsRefusedNamingIt) {
  TempDir dir;
  for (int rate : {1, 7999, 384001}) {
    AudioClip clip;
    clip.sample_rate = rate;
    clip.channels = 1;
    clip.samples.assign(100, 0.0f);
    const std::string path = dir.file("rate" + std::to_string(rate) + ".wav");
    ASSERT_TRUE(write_wav(path, clip, WavEncoding::kPcm16).ok());

    auto sut = read_audio_file(path);

    ASSERT_FALSE(sut.ok()) << rate;
    EXPECT_EQ(sut.error().code(), Errc::kBadFormat);
    EXPECT_THAT(sut.error().message(),
                ::testing::HasSubstr(path + ": sample rate " + std::to_string(rate) + " Hz is " +
                                     (rate < 8000 ? "below 8000" : "above 384000")));
  }
  AudioClip ok;
  ok.sample_rate = 8000;
  ok.channels = 1;
  ok.samples.assign(100, 0.0f);
  ASSERT_TRUE(write_wav(dir.file("ok.wav"), ok, WavEncoding::kPcm16).ok());
  EXPECT_TRUE(read_audio_file(dir.file("ok.wav")).ok());
}

TEST(SimAudioSource, AMissingFileSaysItDoesNotExist) {
  auto sut = read_audio_file("/nonexistent/talk.wav");
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().message(), "audio file /nonexistent/talk.wav does not exist");
}

TEST(SimAudioSource, FromSpecPicksSignalOrFile) {
  auto tone = SimAudioSource::from_spec("tone:440");
  ASSERT_TRUE(tone.ok());
  EXPECT_EQ((*tone)->description(), "sim:tone:440");
  auto missing = SimAudioSource::from_spec("nope.wav");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().code(), Errc::kNotFound);
}

TEST(Signal, ParseRejectsBadSpecsNamingThem) {
  for (const char* spec : {"tone", "tone:-3", "tone:440:2", "noise:x", "hum", "silence:1"}) {
    auto r = parse_signal(spec);
    ASSERT_FALSE(r.ok()) << spec;
    EXPECT_EQ(r.error().code(), Errc::kInvalidArgument);
    EXPECT_NE(r.error().message().find(spec), std::string::npos);
  }
}

// strtoull turned 2^64 into 2^64 - 1 without a word (issue 21, item 6).
TEST(Signal, ASeedBeyond64BitsIsRefusedNamingTheRange) {
  for (const char* spec : {"noise:18446744073709551616", "babble:99999999999999999999999"}) {
    auto r = parse_signal(spec);
    ASSERT_FALSE(r.ok()) << spec;
    EXPECT_EQ(r.error().code(), Errc::kInvalidArgument);
    EXPECT_NE(r.error().message().find(spec), std::string::npos);
    EXPECT_NE(r.error().message().find("out of range (0..18446744073709551615)"), std::string::npos)
        << r.error().message();
  }
  auto largest = parse_signal("noise:18446744073709551615");
  ASSERT_TRUE(largest.ok());
  EXPECT_EQ((*largest)->describe(), "noise:18446744073709551615");
}

// A tone at or above half the sample rate aliases to another frequency: refused at open, when
// the rate is known.
TEST(Signal, AToneAtOrAboveNyquistIsRefusedWhenOpened) {
  for (const char* spec : {"tone:1e9", "tone:8000"}) {
    auto sut = SimAudioSource::from_spec(spec);
    ASSERT_TRUE(sut.ok()) << spec;
    Status s = (*sut)->open(hal::AudioConfig{});
    ASSERT_FALSE(s.ok()) << spec;
    EXPECT_EQ(s.code(), Errc::kInvalidArgument);
    EXPECT_NE(
        s.error().message().find("is not below the Nyquist frequency 8000 Hz of 16000 Hz audio"),
        std::string::npos)
        << s.error().message();
  }
  auto below = SimAudioSource::from_spec("tone:7999");
  ASSERT_TRUE(below.ok());
  EXPECT_TRUE((*below)->open(hal::AudioConfig{}).ok());
}

TEST(Signal, NoiseIsTheSameHoweverItIsCut) {
  auto sut = make_noise(42);
  std::vector<float> whole(1000), parts(1000);
  sut->render(whole.data(), 1000, 16000, 1, 0);
  sut->render(parts.data(), 333, 16000, 1, 0);
  sut->render(parts.data() + 333, 667, 16000, 1, 333);
  EXPECT_EQ(whole, parts);
  std::vector<float> other(1000);
  make_noise(43)->render(other.data(), 1000, 16000, 1, 0);
  EXPECT_NE(whole, other);
}

TEST(Signal, BabbleAlternatesSpeechAndPauses) {
  auto sut = make_babble(5);
  std::vector<float> v(16000 * 20);
  sut->render(v.data(), v.size(), 16000, 1, 0);
  int loud = 0, quiet = 0;
  for (std::size_t w = 0; w + 1600 <= v.size(); w += 1600) {
    std::vector<float> win(v.begin() + w, v.begin() + w + 1600);
    (mt::testing::rms(win) > 0.02 ? loud : quiet)++;
  }
  EXPECT_GT(loud, 40);
  EXPECT_GT(quiet, 20);
}

}  // namespace
}  // namespace mt::sim
