// Faults the daemon survives, on simulated devices with a fast-forward clock: a microphone
// unplugged and back, overrun storms, a stalled device, bad models at reload, readers that
// lag. (Real-time faults, CPU starvation and readers killed mid-read, which need other
// processes, are in daemon_integration_test.cpp.)
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <unistd.h>

#include <condition_variable>
#include <filesystem>
#include <fstream>
#include <map>

#include "daemon_test_util.h"
#include "mt/mesh/mesh_io.h"

namespace mt::daemon {
namespace {

using testing::babble_clip;
using testing::DaemonRig;
using testing::FrameRecord;
using ::testing::HasSubstr;
using testing::RigOptions;

constexpr auto kLong = std::chrono::milliseconds(60000);

uint64_t count_flag(const std::vector<FrameRecord>& frames, uint32_t flag, std::size_t from = 0,
                    std::size_t to = SIZE_MAX) {
  uint64_t n = 0;
  for (std::size_t i = from; i < std::min(to, frames.size()); ++i)
    n += (frames[i].flags & flag) != 0;
  return n;
}

void expect_contiguous(const std::vector<FrameRecord>& frames) {
  for (std::size_t i = 0; i < frames.size(); ++i) {
    ASSERT_EQ(frames[i].number, i) << "frame numbers must not skip or repeat";
  }
}

// ---- the microphone ---------------------------------------------------------------------------

TEST(DaemonFaults, AnUnpluggedMicrophoneIsBridgedWithSilenceAndComesBack) {
  RigOptions o;
  o.clip = babble_clip(4.0);
  o.faults = "loss@1+1";
  DaemonRig rig("unplug", o);
  ASSERT_TRUE(rig.start().ok());

  ASSERT_TRUE(rig.sut().wait().ok());

  const auto frames = rig.log().frames();
  const DaemonStats st = rig.sut().stats();
  expect_contiguous(frames);
  EXPECT_EQ(st.device_losses, 1u);
  EXPECT_EQ(st.audio_overruns, 0u);
  // The second without a microphone became ~30 frames of silence, flagged degraded: the
  // timeline went on, so the clip still gives its 120 frames.
  EXPECT_NEAR(static_cast<double>(frames.size()), 120.0, 4.0);
  EXPECT_GE(st.frames_degraded, 25u);
  EXPECT_LE(st.frames_degraded, 45u);
  EXPECT_EQ(count_flag(frames, MT_SHM_FLAG_DEGRADED, 0, 25), 0u) << "before the unplug";
  EXPECT_EQ(count_flag(frames, MT_SHM_FLAG_DEGRADED, frames.size() - 30), 0u) << "after it is back";
  EXPECT_GT(count_flag(frames, MT_SHM_FLAG_SPEECH, frames.size() - 30), 0u);
}

TEST(DaemonFaults, AnOverrunStormIsCountedAndEveryGapFilled) {
  std::string storm;
  for (int i = 0; i < 10; ++i) storm += "overrun@" + std::to_string(0.5 + 0.25 * i) + "+0.05; ";
  RigOptions o;
  o.clip = babble_clip(4.0);
  o.faults = storm;
  DaemonRig rig("storm", o);
  ASSERT_TRUE(rig.start().ok());

  ASSERT_TRUE(rig.sut().wait().ok());

  const auto frames = rig.log().frames();
  const DaemonStats st = rig.sut().stats();
  expect_contiguous(frames);
  EXPECT_EQ(st.audio_overruns, 10u);
  EXPECT_GE(st.frames_degraded, 10u);
  EXPECT_NEAR(static_cast<double>(frames.size()), 120.0, 4.0);
  EXPECT_EQ(st.animator_resets, 0u) << "short gaps are filled, not a new utterance";
}

// 5 ms lost, less than the capture-time jitter tolerance (15 ms): the stream positions still
// show the gap, which is filled with exactly as much silence and flagged.
TEST(DaemonFaults, AnOverrunShorterThanTheTimestampToleranceIsFilledFromThePositions) {
  RigOptions o;
  o.clip = babble_clip(3.0);
  o.faults = "overrun@1+0.005";
  DaemonRig rig("short-overrun", o);
  ASSERT_TRUE(rig.start().ok());

  ASSERT_TRUE(rig.sut().wait().ok());

  const auto frames = rig.log().frames();
  const DaemonStats st = rig.sut().stats();
  expect_contiguous(frames);
  EXPECT_EQ(st.audio_overruns, 1u);
  EXPECT_GE(st.frames_degraded, 1u) << "the frames over the lost 5 ms are flagged";
  EXPECT_LE(st.frames_degraded, 6u);
  EXPECT_NEAR(static_cast<double>(frames.size()), 90.0, 3.0);
  EXPECT_EQ(st.animator_resets, 0u);
}

TEST(DaemonFaults, AStalledDeviceIsBridgedWithSilenceAndLateAudioIsDropped) {
  RigOptions o;
  o.clip = babble_clip(5.0);
  o.faults = "stall@1+1.5";
  DaemonRig rig("stall", o);
  ASSERT_TRUE(rig.start().ok());

  ASSERT_TRUE(rig.sut().wait().ok());

  const auto frames = rig.log().frames();
  const DaemonStats st = rig.sut().stats();
  expect_contiguous(frames);
  // 1.5 s of stall: after stall_ms (200 ms) the face goes on on silence, ~39 frames.
  EXPECT_GE(st.frames_degraded, 30u) << "the stall, after stall_ms, is silence flagged degraded";
  EXPECT_LE(st.frames_degraded, 50u);
  // A stall longer than the device buffer makes the device itself overrun when it resumes.
  EXPECT_LE(st.audio_overruns, 1u);
  EXPECT_GE(frames.size(), 100u);
  EXPECT_EQ(count_flag(frames, MT_SHM_FLAG_DEGRADED, frames.size() - 30), 0u) << "after the stall";
  std::size_t last_degraded = 0;
  for (std::size_t i = 0; i < frames.size(); ++i)
    if (frames[i].flags & MT_SHM_FLAG_DEGRADED) last_degraded = i;
  EXPECT_GT(count_flag(frames, MT_SHM_FLAG_SPEECH, last_degraded + 1), 5u)
      << "speech after the stall";
}

// A source whose first `failures` open() calls fail with `code`, then opens the wrapped one.
class FailingOpenSource final : public hal::AudioSource {
 public:
  FailingOpenSource(std::unique_ptr<hal::AudioSource> inner, Errc code, int failures,
                    std::shared_ptr<std::atomic<int>> opens)
      : inner_(std::move(inner)), code_(code), failures_(failures), opens_(std::move(opens)) {}

 private:
  Status do_open(const hal::AudioConfig& config) override {
    if (opens_->fetch_add(1) < failures_) return Error(code_, "test: open refused");
    return inner_->open(config);
  }
  Expected<hal::AudioBlock> do_read(std::span<float> out, int64_t timeout_ns) override {
    return inner_->read(out, timeout_ns);
  }
  void do_close() override { inner_->close(); }
  std::string do_describe() const override { return "failing " + inner_->description(); }

  std::unique_ptr<hal::AudioSource> inner_;
  Errc code_;
  int failures_;
  std::shared_ptr<std::atomic<int>> opens_;
};

RigOptions failing_open(Errc code, int failures, std::shared_ptr<std::atomic<int>> opens) {
  RigOptions o;
  o.real_time = true;  // the retry waits a second of real time
  o.wrap = [=](std::unique_ptr<hal::AudioSource> inner) -> std::unique_ptr<hal::AudioSource> {
    return std::make_unique<FailingOpenSource>(std::move(inner), code, failures, opens);
  };
  return o;
}

// A 1 Hz WAV, a tone above Nyquist, an undefined ALSA name: before, the daemon retried such
// an open every second for ever, publishing silence as if the microphone were unplugged.
TEST(DaemonFaults, ASourceThatCanNeverOpenIsFatalNamingTheCause) {
  for (Errc code :
       {Errc::kInvalidArgument, Errc::kBadFormat, Errc::kNotSupported, Errc::kNotFound}) {
    auto opens = std::make_shared<std::atomic<int>>(0);
    DaemonRig rig(std::string("open-") + errc_name(code), failing_open(code, 1000, opens));
    ASSERT_TRUE(rig.start().ok());

    const Status sut = rig.sut().wait();

    ASSERT_FALSE(sut.ok()) << errc_name(code);
    EXPECT_EQ(sut.error().code(), code);
    EXPECT_THAT(sut.error().message(), HasSubstr("cannot open the microphone: test: open refused"));
    EXPECT_EQ(opens->load(), 1) << "not retried";
  }
}

TEST(DaemonFaults, AnOpenThatMaySucceedLaterIsRetried) {
  auto opens = std::make_shared<std::atomic<int>>(0);
  DaemonRig rig("open-busy", failing_open(Errc::kBusy, 1, opens));
  ASSERT_TRUE(rig.start().ok());

  EXPECT_TRUE(rig.log().wait_for(60, kLong)) << "frames after the second open";
  EXPECT_EQ(opens->load(), 2);
  rig.sut().stop();
  EXPECT_TRUE(rig.sut().wait().ok());
}

// ---- reloads ------------------------------------------------------------------------------------

class DaemonReload : public ::testing::Test {
 protected:
  void SetUp() override {
    RigOptions o;
    o.loop = true;
    rig_ = std::make_unique<DaemonRig>("reload", o);
    ASSERT_TRUE(rig_->start().ok());
    ASSERT_TRUE(rig_->log().wait_for(30, kLong));
  }
  // The daemon keeps publishing: `n` more frames arrive.
  void expect_frames_keep_coming(std::size_t n = 30) {
    EXPECT_TRUE(rig_->log().wait_for(rig_->log().size() + n, kLong));
  }
  std::unique_ptr<DaemonRig> rig_;
};

TEST_F(DaemonReload, AMissingModelIsRefusedAndTheOldOneKeepsRunning) {
  Config next = rig_->config();
  next.model_path = "/nonexistent/model.pt";
  const std::string before = rig_->sut().stats().model;

  const Status sut = rig_->sut().reload(next);

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.code(), Errc::kNotFound);
  EXPECT_THAT(sut.error().message(), HasSubstr("/nonexistent/model.pt"));
  EXPECT_EQ(rig_->sut().stats().reloads_refused, 1u);
  EXPECT_EQ(rig_->sut().stats().model, before);
  expect_frames_keep_coming();
}

TEST_F(DaemonReload, ACorruptModelIsRefusedAndTheOldOneKeepsRunning) {
  const std::string garbage = "/tmp/mt-daemon-corrupt-" + std::to_string(::getpid()) + ".mtd";
  std::ofstream(garbage) << "this is not a device model file";
  Config next = rig_->config();
  next.model_path = garbage;

  const Status sut = rig_->sut().reload(next);

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.code(), Errc::kBadFormat);
  EXPECT_THAT(sut.error().message(), HasSubstr(garbage));
  expect_frames_keep_coming();
  const auto frames = rig_->log().frames();
  expect_contiguous(frames);
  std::filesystem::remove(garbage);
}

TEST_F(DaemonReload, AFaceOfAnotherTopologyIsRefused) {
  const std::string ply = "/tmp/mt-daemon-reload-grid-" + std::to_string(::getpid()) + ".ply";
  ASSERT_TRUE(mesh::write_mesh(ply, std::vector<float>{0, 0, 0, 1, 0, 0, 0, 1, 0},
                               std::vector<uint32_t>{0, 1, 2})
                  .ok());
  Config next = rig_->config();
  next.template_path = ply;

  const Status sut = rig_->sut().reload(next);

  ASSERT_FALSE(sut.ok());
  EXPECT_THAT(sut.error().message(), HasSubstr(ply));
  EXPECT_EQ(rig_->sut().stats().reloads_refused, 1u);
  expect_frames_keep_coming();
  std::filesystem::remove(ply);
}

TEST_F(DaemonReload, ANewSeedTakesOverWithoutAHoleInTheFrames) {
  Config next = rig_->config();
  next.seed = 9;

  const Status sut = rig_->sut().reload(next);

  ASSERT_TRUE(sut.ok()) << sut.error().message();
  expect_frames_keep_coming(60);
  const auto frames = rig_->log().frames();
  expect_contiguous(frames);
  for (std::size_t i = 1; i < frames.size(); ++i) {
    const int64_t step = frames[i].capture_ns - frames[i - 1].capture_ns;
    EXPECT_GT(step, 0) << "frame " << i;
    EXPECT_LT(step, 70 * kNsPerMs) << "frame " << i << ": a hole in the face's timeline";
  }
  EXPECT_EQ(count_flag(frames, MT_SHM_FLAG_DEGRADED), 0u);
  EXPECT_EQ(rig_->sut().stats().reloads, 1u);
}

TEST_F(DaemonReload, AnotherModelFileIsLoadedAndTakesOver) {
  // Another file: a copy of the device model, with the template it ships beside it.
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("mt-daemon-reload-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::filesystem::copy_file(testing::kDeviceModel, dir / "other.mtd",
                             std::filesystem::copy_options::overwrite_existing);
  std::filesystem::copy_file(testing::kModels + "/template.ply", dir / "template.ply",
                             std::filesystem::copy_options::overwrite_existing);
  Config next = rig_->config();
  next.model_path = (dir / "other.mtd").string();

  const Status sut = rig_->sut().reload(next);

  ASSERT_TRUE(sut.ok()) << sut.error().message();
  EXPECT_THAT(rig_->sut().stats().model, HasSubstr("other.mtd (int8, native, "));
  expect_frames_keep_coming();
  expect_contiguous(rig_->log().frames());
  std::filesystem::remove_all(dir);
}

// ---- readers ------------------------------------------------------------------------------------

TEST(DaemonReaders, ASlowReaderMissesFramesButNeverGetsATornOneNorSlowsTheDaemon) {
  RigOptions o;
  o.loop = true;
  DaemonRig rig("slow", o);
  ASSERT_TRUE(rig.start().ok());
  mt_client* c = nullptr;
  ASSERT_EQ(mt_client_open(rig.segment().c_str(), &c, nullptr, 0), MT_CLIENT_OK);
  std::vector<float> positions(std::size_t{mt_client_vertex_count(c)} * 3);
  std::map<uint64_t, uint64_t> read;  // frame number → checksum of the copy
  for (int i = 0; i < 15; ++i) {
    mt_frame_info info{};
    if (mt_client_wait_newer(c, MT_CLIENT_ANY_FRAME, 1000, positions.data(), positions.size(),
                             &info) == MT_CLIENT_OK)
      read[info.frame_number] = testing::checksum(positions);
    std::this_thread::sleep_for(std::chrono::milliseconds(40));  // far slower than the daemon
  }
  mt_client_close(c);
  rig.sut().stop();
  ASSERT_TRUE(rig.sut().wait().ok());

  const auto frames = rig.log().frames();
  ASSERT_GE(read.size(), 10u);
  for (const auto& [number, sum] : read) {
    ASSERT_LT(number, frames.size());
    EXPECT_EQ(sum, frames[number].checksum) << "frame " << number;
  }
  EXPECT_GT(frames.size(), read.size() * 2) << "the daemon did not wait for the reader";
  expect_contiguous(frames);
}

// ---- stopping (issue 21: SIGTERM stops the daemon within 2 s in every state) -------------

using SteadyClock = std::chrono::steady_clock;
constexpr auto kStopLimit = std::chrono::milliseconds(2000);

// Something stuck that lets go when opened, or by itself after `limit` (so that a daemon
// without a bound on its stop fails these tests instead of hanging them).
class Gate {
 public:
  void open() {
    {
      std::lock_guard lock(mu_);
      open_ = true;
    }
    cv_.notify_all();
  }
  void wait(std::chrono::milliseconds limit) {
    std::unique_lock lock(mu_);
    cv_.wait_for(lock, limit, [&] { return open_; });
  }

 private:
  std::mutex mu_;
  std::condition_variable cv_;
  bool open_ = false;
};

constexpr auto kStuckFor = std::chrono::milliseconds(6000);

// A driver stuck inside read(): once `stick` is set, read() ignores its timeout and returns
// only when the gate opens (or after kStuckFor).
class StuckSource final : public hal::AudioSource {
 public:
  struct Control {
    std::atomic<bool> stick{false}, inside{false}, closed{false};
    Gate gate;
  };
  StuckSource(std::unique_ptr<hal::AudioSource> inner, std::shared_ptr<Control> control)
      : inner_(std::move(inner)), control_(std::move(control)) {}

 private:
  Status do_open(const hal::AudioConfig& config) override { return inner_->open(config); }
  Expected<hal::AudioBlock> do_read(std::span<float> out, int64_t timeout_ns) override {
    if (control_->stick.load()) {
      control_->inside = true;
      control_->gate.wait(kStuckFor);
    }
    return inner_->read(out, timeout_ns);
  }
  void do_close() override {
    inner_->close();
    control_->closed = true;
  }
  std::string do_describe() const override { return "stuck " + inner_->description(); }

  std::unique_ptr<hal::AudioSource> inner_;
  std::shared_ptr<Control> control_;
};

// Real time from the stop request until wait() has returned and the Daemon is destroyed.
template <typename Stop>
std::chrono::milliseconds time_to_stop(DaemonRig& rig, Stop request_stop, Status* waited) {
  const auto t0 = SteadyClock::now();
  request_stop();
  *waited = rig.sut().wait();
  rig.destroy();
  return std::chrono::duration_cast<std::chrono::milliseconds>(SteadyClock::now() - t0);
}

TEST(DaemonStop, SigtermDuringAReloadThatNeverFinishesStopsWithinTwoSeconds) {
  auto gate = std::make_shared<Gate>();
  auto entered = std::make_shared<std::atomic<bool>>(false);
  RigOptions o;
  o.loop = true;
  o.daemon_options = [gate, entered](DaemonOptions& d) {
    d.handle_signals = true;
    d.reload_config = [gate, entered]() -> Expected<Config> {
      *entered = true;  // a model load that takes for ever
      gate->wait(kStuckFor);
      *entered = false;
      return Error(Errc::kInvalidArgument, "test: the reload was let go");
    };
  };
  DaemonRig rig("stop-reload", o);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.log().wait_for(30, kLong));
  ASSERT_EQ(::kill(::getpid(), SIGHUP), 0);
  ASSERT_TRUE(DaemonRig::eventually([&] { return entered->load(); }));

  Status waited;
  const auto sut = time_to_stop(
      rig, [] { ASSERT_EQ(::kill(::getpid(), SIGTERM), 0); }, &waited);
  gate->open();  // the abandoned reload ends on the Impl the daemon left to it
  EXPECT_TRUE(DaemonRig::eventually([&] { return !entered->load(); }));

  EXPECT_TRUE(waited.ok()) << waited.error().message();
  EXPECT_LE(sut, kStopLimit) << "stop took " << sut.count() << " ms";
  RecordProperty("stop_ms", static_cast<int>(sut.count()));
}

TEST(DaemonStop, StopWhileTheModelSpinsTakesAtMostTwoSeconds) {
  auto spin = std::make_shared<std::atomic<bool>>(false);
  RigOptions o;
  o.loop = true;
  o.real_time = true;  // the audio piles up in the ring behind the slow model...
  o.configure = [](Config& c) { c.max_latency_ms = 5000; };  // ...and is not dropped
  o.daemon_options = [spin](DaemonOptions& d) {
    d.before_model_push = [spin] {
      if (spin->load()) std::this_thread::sleep_for(std::chrono::milliseconds(250));
    };
  };
  DaemonRig rig("stop-spin", o);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.log().wait_for(10, kLong));
  *spin = true;  // 25 times slower than real time from now on
  std::this_thread::sleep_for(std::chrono::milliseconds(1000));

  Status waited;
  const auto sut = time_to_stop(
      rig, [&] { rig.sut().stop(); }, &waited);

  EXPECT_TRUE(waited.ok()) << waited.error().message();
  EXPECT_LE(sut, kStopLimit) << "stop took " << sut.count() << " ms";
  RecordProperty("stop_ms", static_cast<int>(sut.count()));
}

TEST(DaemonStop, StopWhileTheSourceIsStuckInReadTakesAtMostTwoSeconds) {
  auto control = std::make_shared<StuckSource::Control>();
  RigOptions o;
  o.loop = true;
  // The abandoned capture thread still reads the clock when it comes back: one that lives for
  // ever (daemon.h, "Stopping").
  o.real_time = true;
  o.wrap = [control](std::unique_ptr<hal::AudioSource> inner) -> std::unique_ptr<hal::AudioSource> {
    return std::make_unique<StuckSource>(std::move(inner), control);
  };
  DaemonRig rig("stop-stuck", o);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.log().wait_for(10, kLong));
  control->stick = true;
  ASSERT_TRUE(DaemonRig::eventually([&] { return control->inside.load(); }));

  Status waited;
  const auto sut = time_to_stop(
      rig, [&] { rig.sut().stop(); }, &waited);
  control->gate.open();  // the abandoned capture thread closes the source on its way out
  EXPECT_TRUE(DaemonRig::eventually([&] { return control->closed.load(); }));

  EXPECT_TRUE(waited.ok()) << waited.error().message();
  EXPECT_LE(sut, kStopLimit) << "stop took " << sut.count() << " ms";
  RecordProperty("stop_ms", static_cast<int>(sut.count()));
}

// ---- the ring's fill count (issue 21, item 8) ---------------------------------------------

TEST(DaemonRing, AChunkTakenBeforeTheCaptureThreadGoesOnIsNeverCountedOutFirst) {
  // The capture thread is held right after a commit, long enough for the inference thread to
  // take the chunk and look at the fill again: a chunk counted in only after its commit would
  // be counted out first, the fill would underflow and read as a full ring, dropping it all.
  auto commits = std::make_shared<std::atomic<int>>(0);
  RigOptions o;
  o.clip = babble_clip(3.0);
  o.daemon_options = [commits](DaemonOptions& d) {
    d.after_ring_commit = [commits] {
      if (++*commits == 100) std::this_thread::sleep_for(std::chrono::milliseconds(300));
    };
  };
  DaemonRig rig("ring-race", o);
  ASSERT_TRUE(rig.start().ok());

  ASSERT_TRUE(rig.sut().wait().ok());

  const DaemonStats st = rig.sut().stats();
  ASSERT_GE(commits->load(), 100);
  EXPECT_EQ(st.animator_resets, 0u) << "the fill count underflowed: the ring was dropped";
  EXPECT_EQ(st.samples_dropped, 0u);
  expect_contiguous(rig.log().frames());
}

}  // namespace
}  // namespace mt::daemon
