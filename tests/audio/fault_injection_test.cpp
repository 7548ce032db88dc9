// The fault-injecting wrapper: each scripted fault does what hal's contract says a real
// microphone's fault does, at the scripted stream time, reproducibly.
#include <gtest/gtest.h>

#include "audio_test_util.h"
#include "mt/sim/fault_injecting_source.h"
#include "mt/sim/sim_audio_source.h"

namespace mt::sim {
namespace {

using hal::AudioConfig;
using hal::AudioState;

class FaultInjection : public ::testing::Test {
 protected:
  std::unique_ptr<FaultInjectingSource> make(const std::string& script, double dc_level = 0.0) {
    auto parsed = FaultScript::parse(script);
    EXPECT_TRUE(parsed.ok()) << parsed.error().to_string();
    auto inner = dc_level == 0.0
                     ? SimAudioSource::from_signal(make_sine(200, 0.5), {.clock = &clock_})
                     : SimAudioSource::from_clip({16000, 1, std::vector<float>(16000 * 20, static_cast<float>(dc_level))},
                                                 "dc", {.clock = &clock_});
    auto sut = std::make_unique<FaultInjectingSource>(std::move(inner), parsed.value(), &clock_);
    EXPECT_TRUE(sut->open(AudioConfig{}).ok());
    return sut;
  }
  SimulatedClock clock_{SimulatedClock::Mode::kFastForward, 0};
  std::vector<float> buf_ = std::vector<float>(160);
};

TEST_F(FaultInjection, OverrunLosesItsDurationAndIsReportedOnce) {
  auto sut = make("overrun@1+0.5");
  int overruns = 0;
  uint64_t last_end = 0, gap = 0;
  while (clock_.now_ns() < 3 * kNsPerSec) {
    auto r = sut->read(buf_, kNsPerSec);
    if (!r.ok()) {
      ASSERT_EQ(r.error().code(), Errc::kOverrun);
      ++overruns;
      continue;
    }
    if (r->position != last_end) gap += r->position - last_end;
    last_end = r->position + r->frames;
  }
  EXPECT_EQ(overruns, 1);
  EXPECT_NEAR(static_cast<double>(sut->lost_frames()), 8000, 320);
  EXPECT_EQ(gap, sut->lost_frames());
  EXPECT_EQ(sut->fired(FaultKind::kOverrun), 1u);
}

TEST_F(FaultInjection, LossMakesTheMicrophoneUnavailableThenReturns) {
  auto sut = make("loss@1+2");
  std::vector<AudioState> states;
  int gone = 0;
  while (clock_.now_ns() < 4 * kNsPerSec) {
    auto r = sut->read(buf_, kNsPerSec);
    if (!r.ok()) {
      ASSERT_EQ(r.error().code(), Errc::kDeviceGone);
      EXPECT_EQ(sut->state(), AudioState::kUnavailable);
      ++gone;
    } else {
      EXPECT_EQ(sut->state(), AudioState::kRunning);
    }
  }
  EXPECT_NEAR(gone, 200, 2);  // 2 s of 10 ms periods
  EXPECT_EQ(sut->state(), AudioState::kRunning);
}

TEST_F(FaultInjection, StallDeliversNothingThenTheInnerSourceOverruns) {
  auto sut = make("stall@1+0.5");
  int timeouts = 0, overruns = 0;
  while (clock_.now_ns() < 3 * kNsPerSec) {
    auto r = sut->read(buf_, 50 * kNsPerMs);
    if (!r.ok()) {
      if (r.error().code() == Errc::kTimeout) ++timeouts;
      if (r.error().code() == Errc::kOverrun) ++overruns;
    }
  }
  EXPECT_EQ(timeouts, 9);   // 500 ms of stall: nine 50 ms waits fail, the tenth ends with it
  EXPECT_EQ(overruns, 1);   // 500 ms > the 40 ms buffer of the wrapped device
  EXPECT_GT(sut->lost_frames(), 7000u);
}

TEST_F(FaultInjection, ClipSilenceAndDcChangeOnlyTheirStretch) {
  auto sut = make("clip@1+0.5:0.1; silence@2+0.5; dc@3+0.5:0.3", 0.4);
  std::vector<float> all;
  while (all.size() < 16000u * 4) {
    auto r = sut->read(buf_, kNsPerSec);
    ASSERT_TRUE(r.ok());
    all.insert(all.end(), buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>(r->frames));
  }
  EXPECT_FLOAT_EQ(all[16000 / 2], 0.4f);       // untouched before
  EXPECT_FLOAT_EQ(all[16000 + 4000], 0.1f);    // clipped
  EXPECT_FLOAT_EQ(all[32000 + 4000], 0.0f);    // silenced
  EXPECT_FLOAT_EQ(all[48000 + 4000], 0.7f);    // dc offset
  EXPECT_FLOAT_EQ(all[48000 + 12000], 0.4f);   // untouched after
}

TEST(FaultScript, ParsesEveryKindAndSortsByTime) {
  auto sut = FaultScript::parse("dc@3+1:0.2; overrun@1+0.1;loss@2+1");
  ASSERT_TRUE(sut.ok());
  ASSERT_EQ(sut->faults().size(), 3u);
  EXPECT_EQ(sut->faults()[0].kind, FaultKind::kOverrun);
  EXPECT_EQ(sut->faults()[2].kind, FaultKind::kDc);
  EXPECT_FLOAT_EQ(sut->faults()[2].amount, 0.2f);
}

TEST(FaultScript, RejectsBadEntriesNamingThem) {
  for (const char* text : {"boom@1+1", "overrun1+1", "overrun@x+1", "overrun@1", "clip@1+1:3",
                           "loss@1+1junk"}) {
    auto r = FaultScript::parse(text);
    ASSERT_FALSE(r.ok()) << text;
    EXPECT_NE(r.error().message().find(text), std::string::npos) << r.error().message();
  }
}

// Found by fuzzing (tests/fuzz/fuzz_faults.cpp): stall@0+1e300 parsed, then its end in
// stream frames and clock nanoseconds overflowed 64 bits (undefined behaviour) when it fired.
TEST(FaultScript, RejectsTimesBeyondTheBoundNamingIt) {
  for (const char* text : {"stall@0+1e300", "overrun@1e300+1", "loss@1000001+1", "dc@1+2e6:0.1"}) {
    auto r = FaultScript::parse(text);
    ASSERT_FALSE(r.ok()) << text;
    EXPECT_NE(r.error().message().find(text), std::string::npos) << r.error().message();
    EXPECT_NE(r.error().message().find("1000000 s"), std::string::npos) << r.error().message();
  }
  EXPECT_TRUE(FaultScript::parse("loss@1000000+1000000").ok());
}

TEST(FaultScript, RandomIsReproducibleFromItsSeed) {
  auto a = FaultScript::random(7, 600, 10);
  auto b = FaultScript::random(7, 600, 10);
  auto c = FaultScript::random(8, 600, 10);
  EXPECT_EQ(a.to_string(), b.to_string());
  EXPECT_NE(a.to_string(), c.to_string());
  EXPECT_GT(a.faults().size(), 30u);
  EXPECT_LT(a.faults().size(), 100u);
  auto round = FaultScript::parse(a.to_string());
  ASSERT_TRUE(round.ok());
  EXPECT_EQ(round->faults().size(), a.faults().size());
}

TEST_F(FaultInjection, TheSameScriptGivesTheSameStream) {
  auto run = [&] {
    SimulatedClock clock(SimulatedClock::Mode::kFastForward, 0);
    FaultInjectingSource sut(SimAudioSource::from_signal(make_noise(1), {.clock = &clock}),
                             FaultScript::random(3, 20, 2), &clock);
    EXPECT_TRUE(sut.open(AudioConfig{}).ok());
    std::vector<float> b(160);
    std::string trace;
    while (clock.now_ns() < 20 * kNsPerSec) {
      auto r = sut.read(b, 100 * kNsPerMs);
      trace += r.ok() ? std::to_string(r->position) + "," + std::to_string(b[0]) + ";"
                      : std::string(errc_name(r.error().code())) + ";";
    }
    return trace;
  };
  EXPECT_EQ(run(), run());
}

}  // namespace
}  // namespace mt::sim
