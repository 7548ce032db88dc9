// One conformance suite for every AudioSource back end (STYLE.md §6): the contract written in
// hal/include/mt/hal/audio_source.h, checked against the simulated microphone (signal and WAV
// replay), the fault-injecting wrapper with an empty script, and the ALSA back end through
// the real alsa-lib with a `file` capture PCM (no sound card needed).
#include <gtest/gtest.h>

#include <memory>

#include "audio_test_util.h"
#include "mt/hal/alsa_source.h"
#include "mt/sim/fault_injecting_source.h"
#include "mt/sim/sim_audio_source.h"

namespace mt {
namespace {

using hal::AudioConfig;
using hal::AudioSource;
using hal::AudioState;
using testing::TempDir;

constexpr double kToneHz = 440.0;
constexpr int kSeconds = 4;

// Each back end makes a source whose content is a 440 Hz tone of amplitude 0.5.
struct SimSignalBackend {
  static std::unique_ptr<AudioSource> make(TempDir&, SimulatedClock& clock) {
    return sim::SimAudioSource::from_signal(sim::make_sine(kToneHz, 0.5), {.clock = &clock});
  }
};

struct SimWavBackend {  // 48 kHz stereo float WAV, down-mixed and resampled on open
  static std::unique_ptr<AudioSource> make(TempDir& dir, SimulatedClock& clock) {
    sim::AudioClip clip{48000, 2, testing::tone(kToneHz, 48000, 48000 * kSeconds, 2)};
    const std::string path = dir.file("tone.wav");
    EXPECT_TRUE(sim::write_wav(path, clip, sim::WavEncoding::kFloat32).ok());
    auto s = sim::SimAudioSource::from_file(path, {.clock = &clock});
    EXPECT_TRUE(s.ok());
    return s.ok() ? std::move(s.value()) : nullptr;
  }
};

struct FaultWrapperBackend {  // an empty script must change nothing
  static std::unique_ptr<AudioSource> make(TempDir&, SimulatedClock& clock) {
    return std::make_unique<sim::FaultInjectingSource>(
        sim::SimAudioSource::from_signal(sim::make_sine(kToneHz, 0.5), {.clock = &clock}),
        sim::FaultScript(), &clock);
  }
};

struct AlsaFileBackend {  // real alsa-lib: `file` plugin reading raw S16 over `null`
  static std::unique_ptr<AudioSource> make(TempDir& dir, SimulatedClock&) {
    const std::string raw = dir.file("tone.raw");
    testing::write_raw(raw, testing::tone(kToneHz, 16000, 16000 * kSeconds), "s16");
    testing::write_alsa_config(dir.file("asound.conf"), "mic", raw);
    hal::AlsaOptions o;
    o.pcm = "mic";
    o.config_file = dir.file("asound.conf");
    o.formats = {hal::SampleFormat::kS16};
    return std::make_unique<hal::AlsaSource>(o);
  }
};

template <typename Backend>
class AudioSourceConformance : public ::testing::Test {
 protected:
  void SetUp() override {
    sut_ = Backend::make(dir_, clock_);
    ASSERT_NE(sut_, nullptr);
  }
  TempDir dir_;
  SimulatedClock clock_{SimulatedClock::Mode::kFastForward};
  std::unique_ptr<AudioSource> sut_;
};

using Backends =
    ::testing::Types<SimSignalBackend, SimWavBackend, FaultWrapperBackend, AlsaFileBackend>;
TYPED_TEST_SUITE(AudioSourceConformance, Backends);

TYPED_TEST(AudioSourceConformance, ReadBeforeOpenIsClosed) {
  std::vector<float> buf(160);
  auto r = this->sut_->read(buf, kNsPerSec);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code(), Errc::kClosed);
  EXPECT_EQ(this->sut_->state(), AudioState::kClosed);
}

TYPED_TEST(AudioSourceConformance, OpenRejectsInvalidConfigNamingTheField) {
  AudioConfig config;
  config.sample_rate = 12;
  Status s = this->sut_->open(config);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), Errc::kInvalidArgument);
  EXPECT_NE(s.error().message().find("sample_rate = 12"), std::string::npos) << s.error().message();
}

TYPED_TEST(AudioSourceConformance, OpenStartsRunning) {
  ASSERT_TRUE(this->sut_->open(AudioConfig{}).ok());
  EXPECT_EQ(this->sut_->state(), AudioState::kRunning);
  EXPECT_EQ(this->sut_->lost_frames(), 0u);
  EXPECT_FALSE(this->sut_->description().empty());
}

TYPED_TEST(AudioSourceConformance, ReadRejectsAnEmptyBuffer) {
  ASSERT_TRUE(this->sut_->open(AudioConfig{}).ok());
  auto r = this->sut_->read(std::span<float>(), kNsPerSec);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code(), Errc::kInvalidArgument);
}

TYPED_TEST(AudioSourceConformance, DeliversTheRequestedRateAndContent) {
  ASSERT_TRUE(this->sut_->open(AudioConfig{}).ok());
  auto got = testing::capture(*this->sut_, 32000);
  ASSERT_TRUE(got.last.ok()) << got.last.error().to_string();
  ASSERT_GE(got.samples.size(), 32000u);
  // Skip the first 100 ms, where a resampler's filter is still filling.
  std::vector<float> steady(got.samples.begin() + 1600, got.samples.begin() + 32000);
  EXPECT_NEAR(testing::zero_crossing_hz(steady, 16000), kToneHz, 3.0);
  EXPECT_NEAR(testing::rms(steady), 0.5 / std::sqrt(2.0), 0.02);
  for (float s : got.samples) ASSERT_LE(std::abs(s), 1.0f);
}

TYPED_TEST(AudioSourceConformance, PositionsAreContiguousAndTimestampsAdvance) {
  ASSERT_TRUE(this->sut_->open(AudioConfig{}).ok());
  auto got = testing::capture(*this->sut_, 16000, 100);
  ASSERT_TRUE(got.last.ok()) << got.last.error().to_string();
  ASSERT_GE(got.blocks.size(), 2u);
  for (std::size_t i = 1; i < got.blocks.size(); ++i) {
    const auto& prev = got.blocks[i - 1];
    const auto& cur = got.blocks[i];
    ASSERT_EQ(cur.position, prev.position + prev.frames) << "block " << i;
    ASSERT_GE(cur.capture_ns, prev.capture_ns - kNsPerMs) << "block " << i;
  }
  EXPECT_EQ(got.blocks.front().position, 0u);
  EXPECT_EQ(got.overruns, 0);
}

TYPED_TEST(AudioSourceConformance, ReadNeverReturnsMoreThanTheBufferHolds) {
  ASSERT_TRUE(this->sut_->open(AudioConfig{}).ok());
  std::vector<float> buf(7);
  for (int i = 0; i < 20; ++i) {
    auto r = this->sut_->read(buf, kNsPerSec);
    ASSERT_TRUE(r.ok()) << r.error().to_string();
    ASSERT_GE(r->frames, 1u);
    ASSERT_LE(r->frames, 7u);
  }
}

TYPED_TEST(AudioSourceConformance, CloseThenReopenStartsAgain) {
  ASSERT_TRUE(this->sut_->open(AudioConfig{}).ok());
  (void)testing::capture(*this->sut_, 1600);
  this->sut_->close();
  EXPECT_EQ(this->sut_->state(), AudioState::kClosed);
  ASSERT_TRUE(this->sut_->open(AudioConfig{}).ok());
  auto got = testing::capture(*this->sut_, 160);
  ASSERT_FALSE(got.blocks.empty());
  EXPECT_EQ(got.blocks.front().position, 0u);
}

TYPED_TEST(AudioSourceConformance, StateIsReadableFromAnotherThread) {
  ASSERT_TRUE(this->sut_->open(AudioConfig{}).ok());
  AudioState seen = AudioState::kClosed;
  std::thread observer([&] { seen = this->sut_->state(); });
  observer.join();
  EXPECT_EQ(seen, AudioState::kRunning);
}

}  // namespace
}  // namespace mt
