// AlsaSource's recovery from overruns, suspends and unplugs, through the real alsa-lib: the
// capture PCM is mtfault (fault_pcm_plugin.c), an external I/O plugin paced by CLOCK_MONOTONIC
// that fails when the test drops a command file into its control folder. Each sample it
// delivers is its own capture time in frames (modulo 65536), so the tests can tell from the
// audio alone how much sound the device really lost.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "audio_test_util.h"
#include "mt/hal/alsa_source.h"

namespace mt::hal {
namespace {

using mt::testing::TempDir;

constexpr int kRate = 16000;                    // AudioConfig{}: 16 kHz mono, 10 ms periods
constexpr int64_t kFramesPerMs = kRate / 1000;  // 16
// Slack for a loaded 2-core CI machine: scheduling delays, not behaviour.
constexpr int64_t kSlackNs = 250 * kNsPerMs;

// The capture time, in frames modulo 65536, that mtfault wrote into a sample.
uint16_t stamp(float sample) {
  return static_cast<uint16_t>(static_cast<int16_t>(std::lround(sample * 32768.0f)));
}

struct Event {
  int64_t ns = 0;
  std::string what;
  long long n = 0;
};

::testing::AssertionResult open_ok(AlsaSource& sut) {
  Status s = sut.open(AudioConfig{});
  if (s.ok()) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << s.error().to_string();
}

void sleep_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

// The audio read so far: where the stream must go on if nothing was lost.
struct Cursor {
  uint64_t next_position = 0;
  uint16_t next_stamp = 0;
  bool started = false;
};

// Asserts that `block` (its samples in `samples`) continues `cursor` without a gap, in
// positions and in the device's own time stamps, and advances the cursor.
void expect_continues(Cursor& cursor, const AudioBlock& block, const float* samples) {
  ASSERT_GT(block.frames, 0u);
  if (cursor.started) {
    ASSERT_EQ(block.position, cursor.next_position);
    ASSERT_EQ(stamp(samples[0]), cursor.next_stamp) << "a gap in the sound at " << block.position;
  }
  for (std::size_t i = 1; i < block.frames; ++i) {
    ASSERT_EQ(stamp(samples[i]), static_cast<uint16_t>(stamp(samples[0]) + i)) << i;
  }
  cursor.started = true;
  cursor.next_position = block.position + block.frames;
  cursor.next_stamp = static_cast<uint16_t>(stamp(samples[block.frames - 1]) + 1);
}

class AlsaRecoveryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::filesystem::create_directory(control_);
    std::ofstream(dir_.file("asound.conf"))
        << "pcm_type.mtfault { lib \"" MT_FAULT_PCM_PLUGIN "\" }\n"
        << "pcm.mic { type mtfault control \"" << control_ << "\" }\n";
  }

  AlsaOptions options() const {
    AlsaOptions o;
    o.pcm = "mic";
    o.config_file = dir_.file("asound.conf");
    o.reopen_initial_ns = 20 * kNsPerMs;
    o.reopen_max_ns = 160 * kNsPerMs;
    return o;
  }

  // Drops a command file into the control folder, whole (rename), for the plugin to find.
  void command(const std::string& name, const std::string& text = "") {
    const std::string tmp = dir_.file(name + ".tmp");
    std::ofstream(tmp) << text;
    std::filesystem::rename(tmp, control_ + "/" + name);
  }
  std::vector<Event> events_after(const std::string& what, int64_t ns) const {
    std::vector<Event> out = events(what);
    std::erase_if(out, [&](const Event& e) { return e.ns <= ns; });
    return out;
  }
  void withdraw(const std::string& name) { std::filesystem::remove(control_ + "/" + name); }
  bool pending(const std::string& name) const {
    return std::filesystem::exists(control_ + "/" + name);
  }

  // The plugin's log, filtered to one kind of event.
  std::vector<Event> events(const std::string& what) const {
    std::vector<Event> out;
    std::ifstream in(control_ + "/log");
    std::string line;
    while (std::getline(in, line)) {
      std::istringstream fields(line);
      Event e;
      if (fields >> e.ns >> e.what >> e.n && e.what == what) out.push_back(e);
    }
    return out;
  }

  // Reads `frames` frames of uninterrupted audio (no error of any kind), continuing `cursor`.
  void read_contiguous(AlsaSource& sut, Cursor& cursor, std::size_t frames) {
    std::vector<float> buf(160);
    for (std::size_t got = 0; got < frames;) {
      auto r = sut.read(buf, kNsPerSec);
      ASSERT_TRUE(r.ok()) << r.error().to_string();
      expect_continues(cursor, *r, buf.data());
      got += r->frames;
    }
  }

  TempDir dir_;
  std::string control_ = dir_.file("control");
};

TEST_F(AlsaRecoveryTest, TheFaultPcmDeliversItsClockWithoutGaps) {
  AlsaSource sut(options());
  ASSERT_TRUE(open_ok(sut));
  EXPECT_EQ(sut.device_format().rate, kRate);
  Cursor cursor;
  read_contiguous(sut, cursor, 3200);
  EXPECT_EQ(sut.lost_frames(), 0u);
  EXPECT_EQ(sut.state(), AudioState::kRunning);
}

TEST_F(AlsaRecoveryTest, AReaderThatFallsBehindGetsOneOverrunCountingWhatWasLost) {
  AlsaSource sut(options());
  ASSERT_TRUE(open_ok(sut));
  Cursor cursor;
  read_contiguous(sut, cursor, 6400);  // 400 ms of normal capture first
  ASSERT_FALSE(::testing::Test::HasFatalFailure());

  // Act: the reader stalls for 300 ms; the device's buffer holds 40 ms.
  sleep_ms(300);
  std::vector<float> buf(160);
  int overruns = 0;
  std::string message;
  AudioBlock after;
  for (int guard = 0; guard < 100; ++guard) {
    auto r = sut.read(buf, kNsPerSec);
    if (!r.ok()) {
      ASSERT_EQ(r.error().code(), Errc::kOverrun) << r.error().to_string();
      ++overruns;
      message = r.error().message();
      continue;
    }
    if (overruns == 0) {  // what the source had already taken from the device
      expect_continues(cursor, *r, buf.data());
      continue;
    }
    after = *r;
    break;
  }

  // Assert: reported once, counted, and the gap in positions is the gap in the sound.
  ASSERT_EQ(overruns, 1);
  ASSERT_GT(after.frames, 0u);
  const uint64_t position_gap = after.position - cursor.next_position;
  const auto sound_gap = static_cast<uint16_t>(stamp(buf[0]) - cursor.next_stamp);
  EXPECT_EQ(sut.lost_frames(), position_gap);
  EXPECT_NE(message.find("lost " + std::to_string(sut.lost_frames()) + " frames"),
            std::string::npos)
      << message;
  EXPECT_GE(sound_gap, 300 * kFramesPerMs - 640);  // at least the stall, less the buffer
  EXPECT_NEAR(static_cast<double>(sut.lost_frames()), sound_gap, 0.05 * sound_gap + 160)
      << "lost_frames " << sut.lost_frames() << ", the device lost " << sound_gap;
  ASSERT_EQ(events("overrun").size(), 1u);

  // Audio goes on, without further errors.
  Cursor resumed;
  expect_continues(resumed, after, buf.data());
  read_contiguous(sut, resumed, 1600);
  EXPECT_EQ(sut.state(), AudioState::kRunning);
}

TEST_F(AlsaRecoveryTest, AnXrunWhileReadingIsReportedOnce) {
  AlsaSource sut(options());
  ASSERT_TRUE(open_ok(sut));
  Cursor cursor;
  read_contiguous(sut, cursor, 1600);
  ASSERT_FALSE(::testing::Test::HasFatalFailure());

  command("xrun");
  std::vector<float> buf(160);
  int overruns = 0;
  AudioBlock after;
  const int64_t t0 = monotonic_now_ns();
  while (monotonic_now_ns() - t0 < 2 * kNsPerSec) {
    auto r = sut.read(buf, kNsPerSec);
    if (!r.ok()) {
      ASSERT_EQ(r.error().code(), Errc::kOverrun) << r.error().to_string();
      ++overruns;
      continue;
    }
    if (overruns == 0) {
      expect_continues(cursor, *r, buf.data());
      continue;
    }
    after = *r;
    break;
  }

  ASSERT_EQ(overruns, 1);
  EXPECT_FALSE(pending("xrun"));
  ASSERT_EQ(events("xrun").size(), 1u);
  // Little was lost: what sat in the device's buffer and the restart.
  const auto sound_gap = static_cast<uint16_t>(stamp(buf[0]) - cursor.next_stamp);
  EXPECT_EQ(sut.lost_frames(), after.position - cursor.next_position);
  EXPECT_NEAR(static_cast<double>(sut.lost_frames()), sound_gap, 0.05 * sound_gap + 160);
  EXPECT_LT(sound_gap, 640 + kSlackNs / kNsPerMs * kFramesPerMs);
  Cursor resumed;
  expect_continues(resumed, after, buf.data());
  read_contiguous(sut, resumed, 800);
}

TEST_F(AlsaRecoveryTest, ASuspendedDeviceIsResumedAfterRetriesWithoutAnError) {
  AlsaSource sut(options());  // resume_retries = 10, 10 ms apart
  ASSERT_TRUE(open_ok(sut));
  Cursor cursor;
  read_contiguous(sut, cursor, 800);
  ASSERT_FALSE(::testing::Test::HasFatalFailure());

  // Act: suspend; the first 3 resumes answer "not yet".
  command("suspend", "3");
  std::vector<float> buf(160);
  uint64_t last_end = cursor.next_position;
  const int64_t t0 = monotonic_now_ns();
  while (events("resume").empty() && monotonic_now_ns() - t0 < 3 * kNsPerSec) {
    const int64_t t = monotonic_now_ns();
    auto r = sut.read(buf, 500 * kNsPerMs);
    EXPECT_LT(monotonic_now_ns() - t, 500 * kNsPerMs + kSlackNs);
    ASSERT_TRUE(r.ok()) << r.error().to_string();  // a suspend costs the caller nothing
    EXPECT_GE(r->position, last_end);
    last_end = r->position + r->frames;
  }

  // Assert: resumed (not re-prepared) after the three refusals, retries spaced out.
  const std::vector<Event> suspend = events("suspend");
  ASSERT_EQ(suspend.size(), 1u);
  const auto refusals = events("resume-eagain");
  ASSERT_EQ(refusals.size(), 3u);
  ASSERT_EQ(events("resume").size(), 1u);
  EXPECT_EQ(events_after("prepare", suspend[0].ns).size(), 0u);
  for (std::size_t i = 1; i < refusals.size(); ++i) {
    EXPECT_GE(refusals[i].ns - refusals[i - 1].ns, 9 * kNsPerMs) << "retry " << i;
  }
  EXPECT_GE(events("resume")[0].ns - refusals.back().ns, 9 * kNsPerMs);

  // Audio goes on, positions never go back. The device's buffer still holds what it captured
  // before the suspend, then comes what it captures after: skip past that seam.
  for (std::size_t got = 0; got < 800;) {
    auto r = sut.read(buf, kNsPerSec);
    ASSERT_TRUE(r.ok()) << r.error().to_string();
    EXPECT_GE(r->position, last_end);
    last_end = r->position + r->frames;
    got += r->frames;
  }
  Cursor resumed;
  read_contiguous(sut, resumed, 800);
  EXPECT_EQ(sut.state(), AudioState::kRunning);
  EXPECT_EQ(sut.lost_frames(), 0u);
}

TEST_F(AlsaRecoveryTest, ADeviceThatWillNotResumeIsPreparedAgain) {
  AlsaOptions o = options();
  o.resume_retries = 3;
  AlsaSource sut(o);
  ASSERT_TRUE(open_ok(sut));
  Cursor cursor;
  read_contiguous(sut, cursor, 800);
  ASSERT_FALSE(::testing::Test::HasFatalFailure());

  command("suspend", "1000");
  std::vector<float> buf(160);
  const int64_t t0 = monotonic_now_ns();
  while (events("start").size() < 2 && monotonic_now_ns() - t0 < 3 * kNsPerSec) {
    auto r = sut.read(buf, 500 * kNsPerMs);
    ASSERT_TRUE(r.ok()) << r.error().to_string();
  }

  EXPECT_EQ(events("resume-eagain").size(), 3u);  // resume_retries, not a busy loop
  EXPECT_TRUE(events("resume").empty());
  ASSERT_EQ(events("suspend").size(), 1u);
  EXPECT_EQ(events_after("prepare", events("suspend")[0].ns).size(), 1u);
  ASSERT_EQ(events("start").size(), 2u);
  Cursor resumed;
  read_contiguous(sut, resumed, 800);
  EXPECT_EQ(sut.state(), AudioState::kRunning);
}

// Unplugs the device (mtfault's `gone`, with `how`), checks what read() reports while it is
// away and how often it is looked for, then plugs it back in.
class AlsaUnplugTest : public AlsaRecoveryTest,
                       public ::testing::WithParamInterface<const char*> {};

TEST_P(AlsaUnplugTest, AnUnpluggedMicrophoneIsReportedAndReopenedWithBackoff) {
  AlsaSource sut(options());  // reopen after 20 ms, doubling up to 160 ms
  ASSERT_TRUE(open_ok(sut));
  Cursor cursor;
  read_contiguous(sut, cursor, 800);
  ASSERT_FALSE(::testing::Test::HasFatalFailure());

  // Act: unplug.
  const int64_t unplugged_ns = monotonic_now_ns();
  command("gone", GetParam());
  std::vector<float> buf(160);
  Status first = Status::Ok();
  const int64_t t0 = monotonic_now_ns();
  while (first.ok() && monotonic_now_ns() - t0 < 2 * kNsPerSec) {
    auto r = sut.read(buf, 200 * kNsPerMs);
    if (!r.ok()) first = r.error();
  }

  // Assert: "microphone unavailable", never an overrun, and nothing counted as lost.
  ASSERT_FALSE(first.ok());
  EXPECT_EQ(first.code(), Errc::kDeviceGone) << first.error().to_string();
  EXPECT_NE(first.error().message().find("microphone unavailable"), std::string::npos)
      << first.error().message();
  EXPECT_EQ(sut.state(), AudioState::kUnavailable);
  EXPECT_EQ(sut.lost_frames(), 0u);
  EXPECT_EQ(events("close").size(), 1u);

  // While it is away every read() waits out its timeout, no longer, and says why.
  const int64_t away_from = monotonic_now_ns();
  while (monotonic_now_ns() - away_from < 800 * kNsPerMs) {
    const int64_t t = monotonic_now_ns();
    auto r = sut.read(buf, 50 * kNsPerMs);
    const int64_t took = monotonic_now_ns() - t;
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code(), Errc::kDeviceGone) << r.error().to_string();
    EXPECT_NE(r.error().message().find("microphone unavailable"), std::string::npos);
    EXPECT_GE(took, 45 * kNsPerMs);
    EXPECT_LT(took, 50 * kNsPerMs + kSlackNs);
    EXPECT_EQ(sut.state(), AudioState::kUnavailable);
  }

  // Reopen attempts back off: 40, 80, 160, 160 ... ms between them (20 ms before the first).
  const std::vector<Event> tries = events("open-failed");
  ASSERT_GE(tries.size(), 4u);
  EXPECT_LE(tries.size(), 9u);  // 800 ms at 160 ms, not a busy loop
  EXPECT_EQ(sut.reopen_attempts(), tries.size());
  for (std::size_t i = 1; i < tries.size(); ++i) {
    const int64_t expected = std::min<int64_t>(20 * kNsPerMs << i, 160 * kNsPerMs);
    const int64_t gap = tries[i].ns - tries[i - 1].ns;
    EXPECT_GE(gap, expected - 10 * kNsPerMs) << "attempt " << i;
    EXPECT_LT(gap, expected + kSlackNs) << "attempt " << i;
  }

  // Plug it back in: audio flows again, positions go on from where they were.
  withdraw("gone");
  const int64_t t = monotonic_now_ns();
  auto back = sut.read(buf, 2 * kNsPerSec);
  ASSERT_TRUE(back.ok()) << back.error().to_string();
  EXPECT_LT(monotonic_now_ns() - t, 160 * kNsPerMs + 10 * kNsPerMs + kSlackNs);
  EXPECT_EQ(sut.state(), AudioState::kRunning);
  EXPECT_EQ(sut.reopen_attempts(), tries.size() + 1);
  // The jump in positions is the time the device was away (at least the 800 ms above).
  ASSERT_GE(back->position, cursor.next_position) << "positions went back after the reopen";
  const uint64_t jump = back->position - cursor.next_position;
  EXPECT_GE(jump, static_cast<uint64_t>(800 * kFramesPerMs));
  // (at most the time since the unplug, plus what the source held queued: a period or two)
  EXPECT_LE(jump,
            static_cast<uint64_t>((monotonic_now_ns() - unplugged_ns) * kRate / kNsPerSec + 320))
      << "jump " << jump;
  Cursor again;
  expect_continues(again, *back, buf.data());
  read_contiguous(sut, again, 800);
  EXPECT_EQ(sut.lost_frames(), 0u);
}

// "": the PCM goes DISCONNECTED, as a kernel PCM does (-ENODEV from wait and read).
// "pointer": the plugin's pointer callback fails, which ioplug reports as an xrun (-EPIPE);
// the source's prepare then fails with -ENODEV.
INSTANTIATE_TEST_SUITE_P(Alsa, AlsaUnplugTest, ::testing::Values("", "pointer"),
                         [](const ::testing::TestParamInfo<const char*>& param_info) {
                           return std::string(*param_info.param ? "PointerFails" : "Disconnected");
                         });

}  // namespace
}  // namespace mt::hal
