// The privacy GPIO policy on a simulated chip (real-time clock, driven through its backdoor),
// with the audio on a fast-forward clock: mute switch, wear sensor, privacy LED.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <mutex>

#include "daemon_test_util.h"

namespace mt::daemon {
namespace {

using testing::babble_clip;
using testing::DaemonRig;
using testing::FrameRecord;
using testing::RigOptions;

constexpr auto kLong = std::chrono::milliseconds(60000);

RigOptions gpio_rig(bool loop = true) {
  RigOptions o;
  o.gpio = true;
  o.loop = loop;
  return o;
}

bool all_flagged(const std::vector<FrameRecord>& frames, std::size_t last_n, uint32_t flag,
                 bool want) {
  if (frames.size() < last_n) return false;
  for (std::size_t i = frames.size() - last_n; i < frames.size(); ++i)
    if (((frames[i].flags & flag) != 0) != want) return false;
  return true;
}

// Wraps the microphone and notes the LED's level whenever the daemon opens or closes it.
class LedWitness final : public hal::AudioSource {
 public:
  struct Event {
    bool open = false;
    bool led = false;
  };
  LedWitness(std::unique_ptr<hal::AudioSource> inner, std::function<bool()> led)
      : inner_(std::move(inner)), led_(std::move(led)) {}
  ~LedWitness() override { close(); }
  std::vector<Event> events() const {
    std::lock_guard lock(mu_);
    return events_;
  }

 private:
  Status do_open(const hal::AudioConfig& c) override {
    note(true);
    Status s = inner_->open(c);
    set_state(inner_->state());
    return s;
  }
  Expected<hal::AudioBlock> do_read(std::span<float> out, int64_t timeout_ns) override {
    auto r = inner_->read(out, timeout_ns);
    set_state(inner_->state());
    return r;
  }
  void do_close() override {
    if (inner_->state() == hal::AudioState::kClosed) return;
    inner_->close();
    note(false);
  }
  std::string do_describe() const override { return "witness(" + inner_->description() + ")"; }
  void note(bool open) {
    std::lock_guard lock(mu_);
    events_.push_back({open, led_()});
  }
  std::unique_ptr<hal::AudioSource> inner_;
  std::function<bool()> led_;
  mutable std::mutex mu_;
  std::vector<Event> events_;
};

// Wraps the microphone and, after `reads` reads, fails the way a broken driver would.
class BreakingSource final : public hal::AudioSource {
 public:
  BreakingSource(std::unique_ptr<hal::AudioSource> inner, int reads)
      : inner_(std::move(inner)), left_(reads) {}
  ~BreakingSource() override { close(); }

 private:
  Status do_open(const hal::AudioConfig& c) override {
    Status s = inner_->open(c);
    set_state(inner_->state());
    return s;
  }
  Expected<hal::AudioBlock> do_read(std::span<float> out, int64_t timeout_ns) override {
    if (--left_ < 0) return Error(Errc::kIo, "snd_pcm_readi(test) failed: Input/output error");
    return inner_->read(out, timeout_ns);
  }
  void do_close() override { inner_->close(); }
  std::string do_describe() const override { return "breaking(" + inner_->description() + ")"; }
  std::unique_ptr<hal::AudioSource> inner_;
  int left_;
};

TEST(DaemonGpio, MuteClosesTheMicrophoneDarkensTheLedAndTheFaceIdlesOnSilence) {
  DaemonRig rig("mute", gpio_rig());
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.log().wait_for(20, kLong));
  EXPECT_TRUE(rig.led()) << "capturing lights the LED";
  EXPECT_EQ(rig.source().state(), hal::AudioState::kRunning);
  EXPECT_EQ(rig.sut().stats().state, DaemonState::kCapturing);

  rig.set_mute(true);

  ASSERT_TRUE(DaemonRig::eventually([&] {
    return !rig.led() && rig.source().state() == hal::AudioState::kClosed &&
           rig.sut().stats().muted;
  }));
  ASSERT_TRUE(rig.log().wait_for(rig.log().size() + 40, kLong)) << "the face keeps being published";
  EXPECT_TRUE(all_flagged(rig.log().frames(), 20, MT_SHM_FLAG_MUTED, true));
  EXPECT_TRUE(all_flagged(rig.log().frames(), 20, MT_SHM_FLAG_SILENCE, true));
  EXPECT_EQ(rig.sut().stats().state, DaemonState::kMuted);

  rig.set_mute(false);

  ASSERT_TRUE(DaemonRig::eventually(
      [&] { return rig.led() && rig.source().state() == hal::AudioState::kRunning; }));
  ASSERT_TRUE(rig.log().wait_for(rig.log().size() + 60, kLong));
  EXPECT_TRUE(all_flagged(rig.log().frames(), 20, MT_SHM_FLAG_MUTED, false));
  const auto frames = rig.log().frames();
  for (std::size_t i = 0; i < frames.size(); ++i) ASSERT_EQ(frames[i].number, i);
}

TEST(DaemonGpio, MuteModeStopLeavesThePcmOpenButUnread) {
  RigOptions o = gpio_rig();
  o.configure = [](Config& c) { c.mute_mode = MuteMode::kStop; };
  DaemonRig rig("mutestop", o);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.log().wait_for(20, kLong));

  rig.set_mute(true);

  ASSERT_TRUE(DaemonRig::eventually([&] { return !rig.led() && rig.sut().stats().muted; }));
  ASSERT_TRUE(rig.log().wait_for(rig.log().size() + 40, kLong));
  EXPECT_EQ(rig.source().state(), hal::AudioState::kRunning) << "open, not closed";
  EXPECT_TRUE(all_flagged(rig.log().frames(), 20, MT_SHM_FLAG_MUTED, true));

  rig.set_mute(false);

  ASSERT_TRUE(DaemonRig::eventually([&] { return rig.led(); }));
  ASSERT_TRUE(rig.log().wait_for(rig.log().size() + 60, kLong));
  EXPECT_TRUE(all_flagged(rig.log().frames(), 20, MT_SHM_FLAG_MUTED, false));
  EXPECT_EQ(rig.sut().stats().audio_overruns, 0u) << "the stopped PCM's own overrun is expected";
}

TEST(DaemonGpio, MuteModeStopStillClosesThePcmWhenTheHeadsetComesOff) {
  RigOptions o = gpio_rig();
  o.configure = [](Config& c) { c.mute_mode = MuteMode::kStop; };
  DaemonRig rig("stopoff", o);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.log().wait_for(10, kLong));
  rig.set_mute(true);
  ASSERT_TRUE(DaemonRig::eventually([&] { return !rig.led() && rig.sut().stats().muted; }));

  rig.set_worn(false);

  EXPECT_TRUE(
      DaemonRig::eventually([&] { return rig.source().state() == hal::AudioState::kClosed; }));
  EXPECT_FALSE(rig.led());
}

TEST(DaemonGpio, TakingTheHeadsetOffIdlesWithARestFrameAndNoCpu) {
  DaemonRig rig("wear", gpio_rig());
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.log().wait_for(20, kLong));

  rig.set_worn(false);

  ASSERT_TRUE(DaemonRig::eventually([&] {
    return !rig.led() && rig.source().state() == hal::AudioState::kClosed &&
           rig.sut().stats().state == DaemonState::kIdle;
  }));
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const std::size_t frames_when_idle = rig.log().size();
  const int64_t cpu_before = rig.sut().stats().inference_cpu_ns + rig.sut().stats().capture_cpu_ns;
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const int64_t cpu_after = rig.sut().stats().inference_cpu_ns + rig.sut().stats().capture_cpu_ns;
  EXPECT_EQ(rig.log().size(), frames_when_idle) << "no inference while the headset is off";
  EXPECT_LT(cpu_after - cpu_before, 5 * kNsPerMs) << "capture and inference threads asleep";
  const FrameRecord rest = rig.log().frames().back();
  EXPECT_EQ(rest.flags, MT_SHM_FLAG_MUTED | MT_SHM_FLAG_SILENCE);
  EXPECT_EQ(rest.checksum, testing::checksum(testing::shared_assets().template_positions))
      << "the last frame is the face at rest";

  rig.set_worn(true);

  ASSERT_TRUE(DaemonRig::eventually(
      [&] { return rig.led() && rig.source().state() == hal::AudioState::kRunning; }));
  ASSERT_TRUE(rig.log().wait_for(frames_when_idle + 30, kLong));
  const auto frames = rig.log().frames();
  for (std::size_t i = 0; i < frames.size(); ++i) ASSERT_EQ(frames[i].number, i);
}

TEST(DaemonGpio, TheLedIsLitBeforeThePcmOpensAndDarkOnlyAfterItCloses) {
  auto led_query = std::make_shared<std::function<bool()>>();
  LedWitness* witness = nullptr;
  RigOptions o = gpio_rig();
  o.wrap = [&](std::unique_ptr<hal::AudioSource> inner) -> std::unique_ptr<hal::AudioSource> {
    auto w = std::make_unique<LedWitness>(std::move(inner), [led_query] { return (*led_query)(); });
    witness = w.get();
    return w;
  };
  DaemonRig rig("witness", o);
  *led_query = [&rig] { return rig.led(); };
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.log().wait_for(10, kLong));
  auto settle = [&](bool led) {
    ASSERT_TRUE(DaemonRig::eventually([&] { return rig.led() == led; }));
  };

  rig.set_mute(true);
  settle(false);
  rig.set_mute(false);
  settle(true);
  rig.set_worn(false);
  settle(false);
  rig.set_worn(true);
  settle(true);
  ASSERT_TRUE(rig.log().wait_for(rig.log().size() + 10, kLong));
  rig.sut().stop();
  ASSERT_TRUE(rig.sut().wait().ok());

  EXPECT_FALSE(rig.led()) << "off at exit";
  const auto events = witness->events();
  ASSERT_EQ(events.size(), 6u) << "open, close (mute), open, close (off), open, close (stop)";
  for (std::size_t i = 0; i < events.size(); ++i) {
    EXPECT_EQ(events[i].open, i % 2 == 0) << i;
    EXPECT_TRUE(events[i].led) << (events[i].open ? "opened" : "closed")
                               << " with the LED dark, event " << i;
  }
}

TEST(DaemonGpio, TheLedIsDarkAfterTheSourceEnds) {
  RigOptions o = gpio_rig(false);
  o.clip = babble_clip(1.0);
  DaemonRig rig("ledend", o);
  ASSERT_TRUE(rig.start().ok());

  ASSERT_TRUE(rig.sut().wait().ok());

  EXPECT_FALSE(rig.led());
  EXPECT_EQ(rig.log().size(), 30u);
}

TEST(DaemonGpio, TheLedIsDarkAfterAFatalMicrophoneError) {
  RigOptions o = gpio_rig();
  o.wrap = [](std::unique_ptr<hal::AudioSource> inner) -> std::unique_ptr<hal::AudioSource> {
    return std::make_unique<BreakingSource>(std::move(inner), 50);
  };
  DaemonRig rig("ledfatal", o);
  ASSERT_TRUE(rig.start().ok());

  const Status sut = rig.sut().wait();

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.code(), Errc::kIo);
  EXPECT_THAT(sut.error().message(), ::testing::HasSubstr("reading the microphone"));
  EXPECT_FALSE(rig.led());
}

TEST(DaemonGpio, StartingMutedNeverLightsTheLed) {
  RigOptions o = gpio_rig();
  std::atomic<bool> ever_lit{false};
  DaemonRig rig("startmuted", o);
  rig.set_mute(true);  // the switch is already on when the daemon starts
  rig.log().set_tap([&](const PublishedFrame&) { ever_lit = ever_lit || rig.led(); });
  ASSERT_TRUE(rig.start().ok());

  ASSERT_TRUE(rig.log().wait_for(30, kLong));

  EXPECT_FALSE(ever_lit.load());
  EXPECT_FALSE(rig.led());
  EXPECT_EQ(rig.source().state(), hal::AudioState::kClosed) << "never opened";
  EXPECT_TRUE(all_flagged(rig.log().frames(), 30, MT_SHM_FLAG_MUTED, true));
}

}  // namespace
}  // namespace mt::daemon
