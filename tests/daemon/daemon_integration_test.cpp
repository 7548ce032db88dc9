// The daemon end to end on simulated devices: at real-time pace where latency, CPU, the LED's
// timing or starvation is under test (a few seconds each, bounds with margin for a loaded
// 2-core machine), on a fast-forward clock for the talker and the soak.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sched.h>
#include <signal.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <random>
#include <set>

#include "../support/udp_receiver.h"
#include "daemon_test_util.h"
#include "mt/core/stats.h"
#include "mt/facekit/face_model.h"
#include "mt/hostcommon/talker_audio.h"
#include "mt/inference/metrics.h"
#include "mt/mesh/mesh_io.h"
#include "mt/talker/dataset.h"

namespace mt::daemon {
namespace {

using testing::babble_clip;
using testing::Child;
using testing::DaemonRig;
using testing::FrameRecord;
using testing::RigOptions;
using testing::SegmentReader;
using namespace std::chrono_literals;

constexpr auto kLong = std::chrono::milliseconds(60000);

double ms(int64_t ns) { return static_cast<double>(ns) / 1e6; }

std::vector<double> latencies_ms(const std::vector<FrameRecord>& frames, int64_t from_ns,
                                 int64_t to_ns = INT64_MAX) {
  std::vector<double> out;
  for (const FrameRecord& f : frames)
    if (f.publish_ns >= from_ns && f.publish_ns < to_ns &&
        (f.flags & (MT_SHM_FLAG_MUTED | MT_SHM_FLAG_DEGRADED)) == 0)
      out.push_back(ms(f.publish_ns - f.capture_ns));
  return out;
}

void expect_contiguous(const std::vector<FrameRecord>& frames) {
  for (std::size_t i = 0; i < frames.size(); ++i) ASSERT_EQ(frames[i].number, i);
}

RigOptions real_time_rig(bool gpio = false) {
  RigOptions o;
  o.real_time = true;
  o.loop = true;
  o.clip = babble_clip(6.0);
  o.gpio = gpio;
  return o;
}

// ---- real time ----------------------------------------------------------------------------------

TEST(DaemonRealTime, LatencyAndInferenceCpuMeetTheGoals) {
  DaemonRig rig("latency", real_time_rig());
  ASSERT_TRUE(rig.start().ok());
  const int64_t t0 = monotonic_now_ns();
  const int64_t cpu0 = rig.sut().stats().inference_cpu_ns;

  std::this_thread::sleep_for(4s);

  const int64_t wall = monotonic_now_ns() - t0;
  const DaemonStats st = rig.sut().stats();
  const double cpu_share =
      static_cast<double>(st.inference_cpu_ns - cpu0) / static_cast<double>(wall);
  const auto lat = latencies_ms(rig.log().frames(), t0 + kNsPerSec);  // after warming up
  const double p50 = quantile(lat, 0.5), p99 = quantile(lat, 0.99);
  std::printf(
      "[ measured ] sound -> published mesh p50 %.1f ms, p99 %.1f ms (%zu frames); inference "
      "thread %.1f%% of one core; capture thread %.2f%%; %.1f fps\n",
      p50, p99, lat.size(), 100 * cpu_share,
      100.0 * static_cast<double>(st.capture_cpu_ns) / static_cast<double>(wall), st.fps);
  ::testing::Test::RecordProperty("latency_ms_p50", std::to_string(p50));
  ::testing::Test::RecordProperty("latency_ms_p99", std::to_string(p99));
  ::testing::Test::RecordProperty("inference_cpu_percent", std::to_string(100 * cpu_share));
  ASSERT_GT(lat.size(), 60u);
  // The goal is 150 ms with the default 100 ms look-ahead: 125 ms of look-ahead and mel
  // window, one 10 ms period, compute. p99 has room for a loaded machine's scheduling.
  const double slack = testing::kSanitized ? 3.0 : 1.0;  // a sanitizer build is not the product
  EXPECT_LE(p50, testing::kSanitized ? 200.0 : 150.0);
  EXPECT_LE(p99, testing::kSanitized ? 400.0 : 250.0);
  EXPECT_LE(cpu_share, 0.25 * slack) << "inference CPU goal: 25% of one core";
  EXPECT_NEAR(st.fps, 30.0, 3.0);
  expect_contiguous(rig.log().frames());
}

// Issue 20: senders whose receivers are not there never slow a frame: each datagram is one
// non-blocking send, a refused one counted. Two senders at once, within the latency and CPU
// goals: Live Link Face to a closed local port, OSC to VRChat (the most datagrams: one per
// parameter) at an address nobody has (TEST-NET-1, RFC 5737: unreachable, or lost on the way).
TEST(DaemonRealTime, TwoSendersToAbsentReceiversNeverSlowAFrame) {
  int closed_port = 0;
  {
    mt::testing::UdpReceiver gone;
    closed_port = gone.port();
  }
  RigOptions o = real_time_rig();
  o.configure = [&](Config& c) {
    c.livelink_enabled = true;
    c.livelink_port = closed_port;
    c.osc_enabled = true;
    c.osc_protocol = "vrchat";
    c.osc_address = "192.0.2.1";
  };
  DaemonRig rig("closed-port", o);
  ASSERT_TRUE(rig.start().ok());
  const int64_t t0 = monotonic_now_ns();
  const int64_t cpu0 = rig.sut().stats().inference_cpu_ns;
  std::this_thread::sleep_for(3s);
  const int64_t wall = monotonic_now_ns() - t0;
  const DaemonStats st = rig.sut().stats();
  const double cpu_share =
      static_cast<double>(st.inference_cpu_ns - cpu0) / static_cast<double>(wall);
  const auto lat = latencies_ms(rig.log().frames(), t0 + kNsPerSec);
  const double p50 = quantile(lat, 0.5), p99 = quantile(lat, 0.99);
  std::printf(
      "[ measured ] Live Link to a closed port, OSC (vrchat) to 192.0.2.1: sound -> published "
      "mesh p50 "
      "%.1f ms, p99 %.1f ms (%zu frames); inference thread %.1f%% of one core; %llu datagrams "
      "sent, %llu refused\n",
      p50, p99, lat.size(), 100 * cpu_share, static_cast<unsigned long long>(st.output_sent),
      static_cast<unsigned long long>(st.output_dropped));
  ASSERT_GT(lat.size(), 40u);
  EXPECT_GT(st.output_dropped, 0u) << "the closed port refuses them";
  EXPECT_GT(st.output_sent + st.output_dropped, 50u * st.frames_published)
      << "Live Link's one datagram and OSC's one per parameter, every frame";
  const double slack = testing::kSanitized ? 3.0 : 1.0;
  EXPECT_LE(p50, testing::kSanitized ? 200.0 : 150.0);
  EXPECT_LE(p99, testing::kSanitized ? 400.0 : 250.0);
  EXPECT_LE(cpu_share, 0.25 * slack) << "inference CPU goal: 25% of one core";
  EXPECT_NEAR(st.fps, 30.0, 3.0);
  expect_contiguous(rig.log().frames());
}

TEST(DaemonRealTime, PuttingTheHeadsetBackOnResumesCaptureWithin100ms) {
  RigOptions o = real_time_rig(true);
  o.configure = [](Config& c) { c.debounce_ms = 10; };
  DaemonRig rig("resume", o);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.log().wait_for(5, 10s));
  std::vector<double> resume_ms;
  for (int i = 0; i < 3; ++i) {
    rig.set_worn(false);
    ASSERT_TRUE(DaemonRig::eventually(
        [&] { return rig.sut().stats().state == DaemonState::kIdle && !rig.led(); }));
    std::this_thread::sleep_for(100ms);
    const int64_t t = monotonic_now_ns();
    rig.set_worn(true);
    ASSERT_TRUE(DaemonRig::eventually(
        [&] { return rig.led() && rig.source().state() == hal::AudioState::kRunning; }, 2s));
    resume_ms.push_back(ms(monotonic_now_ns() - t));
  }
  ASSERT_TRUE(rig.log().wait_for(rig.log().size() + 10, 5s)) << "frames follow";
  std::sort(resume_ms.begin(), resume_ms.end());
  std::printf(
      "[ measured ] wear sensor on -> capturing (LED lit, PCM running): %.1f / %.1f / %.1f ms "
      "(10 ms debounce included)\n",
      resume_ms[0], resume_ms[1], resume_ms[2]);
  EXPECT_LE(resume_ms[1], 100.0);
}

TEST(DaemonRealTime, AnUnpluggedMicrophoneDarkensTheLedWhileFramesKeepFlowing) {
  RigOptions o = real_time_rig(true);
  o.faults = "loss@1+1";
  DaemonRig rig("unplug-rt", o);
  ASSERT_TRUE(rig.start().ok());
  const int64_t t0 = monotonic_now_ns();
  auto at = [&](double s) {
    std::this_thread::sleep_until(
        std::chrono::steady_clock::now() +
        std::chrono::nanoseconds(t0 + static_cast<int64_t>(s * 1e9) - monotonic_now_ns()));
  };

  at(0.6);
  EXPECT_TRUE(rig.led());
  at(1.5);
  const bool led_while_gone = rig.led();
  const DaemonState state_while_gone = rig.sut().stats().state;
  at(2.6);
  const bool led_back = rig.led();
  at(3.0);
  rig.sut().stop();
  ASSERT_TRUE(rig.sut().wait().ok());

  EXPECT_FALSE(led_while_gone) << "LED off while the microphone is gone";
  EXPECT_EQ(state_while_gone, DaemonState::kUnavailable);
  EXPECT_TRUE(led_back) << "lit again once it is back";
  const auto frames = rig.log().frames();
  expect_contiguous(frames);
  // Frames of the time the microphone was away (by the time they show): all stand-ins.
  std::size_t during = 0, degraded = 0;
  for (const FrameRecord& f : frames) {
    if (f.capture_ns >= t0 + 1200 * kNsPerMs && f.capture_ns < t0 + 1800 * kNsPerMs) {
      ++during;
      degraded += (f.flags & MT_SHM_FLAG_DEGRADED) != 0;
    }
  }
  EXPECT_GE(during, 14u) << "the face goes on at ~30 fps while the microphone is gone";
  EXPECT_EQ(degraded, during);
  const DaemonStats st = rig.sut().stats();
  EXPECT_EQ(st.device_losses, 1u);
  EXPECT_FALSE(rig.led());
}

TEST(DaemonRealTime, AStalledInferenceThreadDropsTheOldestAudioAndRecovers) {
  DaemonRig rig("behind", real_time_rig());
  std::atomic<bool> stalled{false};
  rig.log().set_tap([&](const PublishedFrame& f) {
    if (f.frame_number == 30 && !stalled.exchange(true)) std::this_thread::sleep_for(700ms);
  });
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(DaemonRig::eventually([&] { return stalled.load(); }, 10s));
  const int64_t after_stall = monotonic_now_ns() + 700 * kNsPerMs;

  std::this_thread::sleep_for(2500ms);
  rig.sut().stop();
  ASSERT_TRUE(rig.sut().wait().ok());

  const DaemonStats st = rig.sut().stats();
  const auto frames = rig.log().frames();
  expect_contiguous(frames);
  EXPECT_GE(st.frames_dropped, 5u) << "~700 ms behind, beyond the 175 ms budget";
  EXPECT_GE(st.animator_resets, 1u);
  std::size_t degraded_after = 0;
  for (const FrameRecord& f : frames)
    degraded_after += f.publish_ns >= after_stall && (f.flags & MT_SHM_FLAG_DEGRADED);
  EXPECT_GE(degraded_after, 1u) << "the restarted utterance's first frames";
  const auto lat = latencies_ms(frames, after_stall + 500 * kNsPerMs);
  ASSERT_GT(lat.size(), 20u);
  EXPECT_LE(quantile(lat, 0.5), 200.0) << "latency is back to normal instead of growing";
  EXPECT_LE(quantile(lat, 0.99), 300.0 + 50.0);
}

TEST(DaemonRealTime, CpuStarvationByCompetingProcessesIsBoundedAndCounted) {
  std::atomic<pid_t> inference_tid{0};
  RigOptions o = real_time_rig();
  o.on_thread_start = [&](const char* name) {
    if (std::string(name) == "inference") inference_tid = static_cast<pid_t>(::syscall(SYS_gettid));
  };
  DaemonRig rig("starve", o);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.log().wait_for(30, 10s));
  ASSERT_NE(inference_tid.load(), 0);

  // Busy processes, pinned with the inference thread to one CPU, for 1.5 s.
  cpu_set_t all, one;
  ASSERT_EQ(::sched_getaffinity(inference_tid, sizeof all, &all), 0);
  CPU_ZERO(&one);
  CPU_SET(0, &one);
  std::vector<std::unique_ptr<Child>> hogs;
  for (int i = 0; i < 24; ++i) {
    hogs.push_back(Child::spawn("/bin/sh", {"-c", "while :; do :; done"}));
    ASSERT_TRUE(hogs.back());
    (void)::sched_setaffinity(hogs.back()->pid(), sizeof one, &one);
  }
  ASSERT_EQ(::sched_setaffinity(inference_tid, sizeof one, &one), 0);
  const int64_t starve_start = monotonic_now_ns();
  std::this_thread::sleep_for(1500ms);
  hogs.clear();  // SIGKILL
  (void)::sched_setaffinity(inference_tid, sizeof all, &all);
  const int64_t starve_end = monotonic_now_ns();
  std::this_thread::sleep_for(2000ms);
  rig.sut().stop();
  ASSERT_TRUE(rig.sut().wait().ok());

  const DaemonStats st = rig.sut().stats();
  const auto frames = rig.log().frames();
  expect_contiguous(frames);
  const auto during = latencies_ms(frames, starve_start, starve_end);
  const auto after = latencies_ms(frames, starve_end + 700 * kNsPerMs);
  std::printf(
      "[ measured ] starved: %zu frames in 1.5 s, latency max %.0f ms; dropped %llu frames, "
      "%llu degraded; afterwards p50 %.0f ms p99 %.0f ms\n",
      during.size(), during.empty() ? 0.0 : *std::max_element(during.begin(), during.end()),
      static_cast<unsigned long long>(st.frames_dropped),
      static_cast<unsigned long long>(st.frames_degraded), quantile(after, 0.5),
      quantile(after, 0.99));
  if (st.frames_dropped > 0) {
    EXPECT_GT(st.frames_degraded, 0u) << "drops are flagged";
  }
  // Bounded by max_latency_ms, plus one model step. (Not under a sanitizer: a starved,
  // instrumented model step alone takes longer than that.)
  if (!testing::kSanitized) {
    for (double l : during) EXPECT_LE(l, 300.0 + 150.0) << "bounded by max_latency_ms";
  }
  ASSERT_GT(after.size(), 20u) << "the daemon goes on after the starvation";
  EXPECT_LE(quantile(after, 0.5), 200.0);
}

TEST(DaemonRealTime, MuteWearAndLedStayConsistentWithAnUnplugInTheMiddle) {
  RigOptions o = real_time_rig(true);
  o.faults = "loss@1+0.6";  // 1 s after each opening of the microphone
  o.configure = [](Config& c) { c.debounce_ms = 10; };
  DaemonRig rig("scenario", o);
  ASSERT_TRUE(rig.start().ok());
  const int64_t t0 = monotonic_now_ns();
  auto at = [&](double s) {
    const int64_t t = t0 + static_cast<int64_t>(s * 1e9);
    while (monotonic_now_ns() < t) std::this_thread::sleep_for(1ms);
  };
  auto state = [&] { return rig.sut().stats().state; };
  auto settles = [&](const std::function<bool()>& p) { return DaemonRig::eventually(p, 400ms); };

  at(0.5);
  EXPECT_TRUE(rig.led() && state() == DaemonState::kCapturing);
  at(1.3);  // unplugged
  EXPECT_TRUE(settles([&] { return !rig.led() && state() == DaemonState::kUnavailable; }));
  at(1.9);  // back
  EXPECT_TRUE(settles([&] { return rig.led() && state() == DaemonState::kCapturing; }));
  at(2.1);
  rig.set_mute(true);
  EXPECT_TRUE(
      settles([&] { return !rig.led() && rig.source().state() == hal::AudioState::kClosed; }));
  at(2.5);
  const std::size_t muted_frames = rig.sut().stats().frames_muted;
  EXPECT_GE(muted_frames, 5u) << "the face idles while muted";
  rig.set_worn(false);
  EXPECT_TRUE(settles([&] { return !rig.led() && state() == DaemonState::kIdle; }));
  at(2.9);
  const std::size_t idle_frames = rig.log().size();
  rig.set_worn(true);  // still muted: no capture, no LED
  EXPECT_TRUE(settles([&] { return state() == DaemonState::kMuted; }));
  EXPECT_FALSE(rig.led());
  EXPECT_EQ(rig.source().state(), hal::AudioState::kClosed);
  at(3.3);
  EXPECT_GT(rig.log().size(), idle_frames + 5) << "muted frames flow again";
  const int64_t unmute = monotonic_now_ns();
  rig.set_mute(false);
  EXPECT_TRUE(DaemonRig::eventually([&] { return rig.led(); }, 1s));
  const double unmute_ms = ms(monotonic_now_ns() - unmute);
  at(3.9);
  rig.sut().stop();
  ASSERT_TRUE(rig.sut().wait().ok());

  EXPECT_LE(unmute_ms, 100.0);
  EXPECT_FALSE(rig.led()) << "off at exit";
  const auto frames = rig.log().frames();
  expect_contiguous(frames);
  EXPECT_EQ(frames.back().flags & MT_SHM_FLAG_MUTED, 0u) << "live again at the end";
  EXPECT_EQ(rig.sut().stats().device_losses, 1u);
}

TEST(DaemonReadersIntegration, ReadersKilledMidReadLeaveTheDaemonAndOtherReadersUntouched) {
  RigOptions o = real_time_rig();
  DaemonRig rig("crash", o);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.log().wait_for(10, 10s));
  std::mt19937 rng(3);
  for (int k = 0; k < 4; ++k) {
    // `meshtalk watch` attached and reading, killed at a random moment.
    auto reader =
        Child::spawn(MESHTALK_BIN, {"watch", "--shm", rig.segment(), "--timeout-ms", "-1"});
    ASSERT_TRUE(reader);
    std::this_thread::sleep_for(std::chrono::milliseconds(150 + rng() % 150));
    reader->signal(SIGKILL);
    EXPECT_EQ(reader->wait(), 128 + SIGKILL);
  }
  SegmentReader after(rig.segment());
  ASSERT_TRUE(DaemonRig::eventually([&] { return after.seen().size() >= 15; }, 10s));
  after.stop();
  rig.sut().stop();
  ASSERT_TRUE(rig.sut().wait().ok());

  const auto frames = rig.log().frames();
  expect_contiguous(frames);
  for (const auto& s : after.seen()) {
    ASSERT_LT(s.number, frames.size());
    EXPECT_EQ(s.checksum, frames[s.number].checksum) << "frame " << s.number;
  }
  // Nothing stalled the daemon: ~30 frames a second all along.
  EXPECT_NEAR(rig.sut().stats().fps, 30.0, 3.0);
}

// ---- the talker, fast-forward
// ---------------------------------------------------------------------

// sim:talker:SEED speaks in every test voice, those of the recorded speakers (flite,
// festival) included: SEED 5-7 failed while the source called espeak-ng's engine directly.
TEST(DaemonTalker, EverySeedOfATestVoiceSpeaks) {
  std::set<std::string> voices;
  for (uint64_t seed = 0; seed < 8; ++seed) {
    auto sut = hostcommon::make_talker_audio(seed, {.sentences = 1});
    ASSERT_TRUE(sut.ok()) << "seed " << seed << ": " << sut.error().message();
    EXPECT_GT(sut->audio.samples.size(), 16000u) << sut->voice.describe();
    voices.insert(sut->voice.name);
  }
  EXPECT_EQ(voices.size(), 8u);
}

TEST(DaemonTalker, HeldOutSentencesReachAReaderEveryFrameWholeAndInOrder) {
  auto speech = hostcommon::make_talker_audio(7, {.sentences = 3});
  ASSERT_TRUE(speech.ok()) << speech.error().message();
  RigOptions o;
  o.clip = speech->audio;
  o.configure = [](Config& c) { c.slots = 64; };
  DaemonRig rig("talker", o);
  SegmentReader reader(rig.segment());
  rig.log().set_tap(
      [&](const PublishedFrame& f) { (void)reader.wait_seen(f.frame_number, 2000ms); });
  ASSERT_TRUE(rig.start().ok());

  ASSERT_TRUE(rig.sut().wait().ok());
  reader.stop();

  const auto published = rig.log().frames();
  const auto seen = reader.seen();
  ASSERT_EQ(published.size(), speech->audio.samples.size() * 30 / 16000);
  ASSERT_EQ(seen.size(), published.size()) << "none lost";
  for (std::size_t i = 0; i < seen.size(); ++i) {
    ASSERT_EQ(seen[i].number, i) << "none repeated, none skipped";
    ASSERT_EQ(seen[i].checksum, published[i].checksum) << "frame " << i << " torn";
  }
  // Speech flags follow the sentences: frames inside an utterance are mostly speech, the
  // lead-in silence is silence.
  std::size_t inside = 0, inside_speech = 0, lead = 0, lead_silence = 0;
  for (std::size_t i = 0; i < published.size(); ++i) {
    const std::size_t sample = i * 16000 / 30;
    bool in = false;
    for (std::size_t u = 0; u < speech->utterances.size(); ++u) {
      const std::size_t from = speech->starts[u] + 4000,
                        to = speech->starts[u] + speech->utterances[u].audio.samples.size() - 4000;
      in = in || (sample >= from && sample < to);
    }
    if (in) {
      ++inside;
      inside_speech += (published[i].flags & MT_SHM_FLAG_SPEECH) != 0;
    }
    if (sample + 1600 < speech->starts[0]) {
      ++lead;
      lead_silence += (published[i].flags & MT_SHM_FLAG_SILENCE) != 0;
    }
  }
  ASSERT_GT(inside, 60u);
  EXPECT_GE(static_cast<double>(inside_speech) / static_cast<double>(inside), 0.6);
  ASSERT_GT(lead, 5u);
  EXPECT_EQ(lead_silence, lead);
  EXPECT_EQ(rig.sut().stats().frames_degraded, 0u);
}

// ---- soak, fast-forward
// ----------------------------------------------------------------------------

TEST(DaemonSoak, TenSimulatedMinutesOfSpeechMutesHeadsetOffAndFaultsKeepMemoryFlat) {
  RigOptions o;
  o.clip = babble_clip(8.0);
  o.loop = true;
  o.gpio = true;
  o.faults = "overrun@1+0.1; loss@2.5+0.5; stall@5+0.4";  // again after every reopening
  o.configure = [](Config& c) { c.debounce_ms = 5; };
  DaemonRig rig("soak", o);
  ASSERT_TRUE(rig.start().ok());
  SimulatedClock& clock = rig.clock();
  const int64_t start = clock.now_ns();
  auto run_for = [&](double s) {
    const int64_t until = clock.now_ns() + static_cast<int64_t>(s * 1e9);
    ASSERT_TRUE(DaemonRig::eventually([&] { return clock.now_ns() >= until; }, kLong));
  };
  uint64_t rss_warm = 0;
  constexpr int kCycles = 10;  // each one simulated minute
  for (int cycle = 0; cycle < kCycles; ++cycle) {
    run_for(7.0);  // speaking, through an overrun, an unplug and a stall
    rig.set_mute(true);
    ASSERT_TRUE(
        DaemonRig::eventually([&] { return rig.sut().stats().state == DaemonState::kMuted; }));
    run_for(3.0);  // the face idles
    rig.set_mute(false);
    rig.set_worn(false);
    ASSERT_TRUE(
        DaemonRig::eventually([&] { return rig.sut().stats().state == DaemonState::kIdle; }));
    // The headset lies on the table for the rest of the minute.
    clock.set(start + static_cast<int64_t>(cycle + 1) * 60 * kNsPerSec);
    rig.set_worn(true);
    ASSERT_TRUE(
        DaemonRig::eventually([&] { return rig.sut().stats().state != DaemonState::kIdle; }));
    if (cycle == 1) rss_warm = testing::rss_bytes();
  }
  const uint64_t rss_end = testing::rss_bytes();
  const double simulated_min = static_cast<double>(clock.now_ns() - start) / 60e9;
  rig.sut().stop();
  ASSERT_TRUE(rig.sut().wait().ok());

  const DaemonStats st = rig.sut().stats();
  std::printf(
      "[ measured ] soak: %.1f simulated minutes, %llu frames, RSS %.1f -> %.1f MB, "
      "%llu overruns, %llu unplugs, %llu degraded\n",
      simulated_min, static_cast<unsigned long long>(st.frames_published),
      static_cast<double>(rss_warm) / 1e6, static_cast<double>(rss_end) / 1e6,
      static_cast<unsigned long long>(st.audio_overruns),
      static_cast<unsigned long long>(st.device_losses),
      static_cast<unsigned long long>(st.frames_degraded));
  EXPECT_GE(simulated_min, 10.0);
  if (!testing::kSanitized) {  // ASan's quarantine holds freed memory; LeakSanitizer checks leaks
    EXPECT_LT(static_cast<double>(rss_end) - static_cast<double>(rss_warm), 4e6)
        << "memory stays flat";
  }
  expect_contiguous(rig.log().frames());
  EXPECT_GE(st.device_losses, static_cast<uint64_t>(kCycles));
  EXPECT_GE(st.audio_overruns, static_cast<uint64_t>(kCycles));
  EXPECT_GE(st.frames_published, static_cast<uint64_t>(kCycles) * 250);
  EXPECT_FALSE(rig.led());
}

}  // namespace
}  // namespace mt::daemon

// ---- lip error against `meshtalk-lab eval`, fast-forward
// ---------------------------------------------

namespace mt::daemon {
namespace {

// The first held-out (test split) sequence of the models' dataset, said into the simulated
// microphone by its own person, with the seed `meshtalk-lab eval` samples it with: the daemon's
// lip error against the ground truth is the evaluation's (within 10%). The daemon runs the
// device model file, the evaluation the int8 TorchScript file it was made from.
TEST(DaemonEval, LipErrorOfAHeldOutSequenceIsWithinTenPercentOfMeshtalkEval) {
  const std::string split = testing::kModels + "/dataset/test";
  auto seq = talker::read_sequence(split + "/seq_000000");
  ASSERT_TRUE(seq.ok()) << seq.error().message();
  auto dir = facekit::find_facekit_dir("");
  ASSERT_TRUE(dir.ok());
  auto face = facekit::FaceModel::load(*dir);
  ASSERT_TRUE(face.ok());
  const std::size_t stride = std::size_t{face->vertex_count()} * 3;
  std::vector<float> person(stride);
  ASSERT_TRUE(face->identity_face(seq->identity, person).ok());
  const std::string ply = "/tmp/mt-daemon-eval-" + std::to_string(::getpid()) + ".ply";
  ASSERT_TRUE(mesh::write_mesh(ply, person, face->triangles()).ok());
  auto audio = sim::read_audio_file(seq->audio_path);
  ASSERT_TRUE(audio.ok());
  auto clip = sim::convert_clip(*audio, 16000, 1);
  ASSERT_TRUE(clip.ok());
  // `meshtalk-lab eval` runs in parallel with the daemon.
  auto eval =
      Child::spawn(MESHTALK_LAB_BIN, {"eval", "--model", testing::kInt8Model, "--data", split,
                                      "--seeds", "1", "--max-sequences", "1", "--json"});
  ASSERT_TRUE(eval);

  RigOptions o;
  o.clip = *clip;
  o.keep_positions = true;
  o.configure = [&](Config& c) {
    c.template_path = ply;
    c.seed = 1000003;  // training/eval.py's noise seed of sequence 0, first seed
  };
  DaemonRig rig("eval", o);
  ASSERT_TRUE(rig.start().ok());
  ASSERT_TRUE(rig.sut().wait().ok());
  const auto meshes = rig.log().positions();
  ASSERT_EQ(meshes.size(), seq->frames);
  std::vector<float> pred, truth(stride * seq->frames);
  for (const auto& m : meshes) pred.insert(pred.end(), m.begin(), m.end());
  for (uint32_t f = 0; f < seq->frames; ++f)
    ASSERT_TRUE(
        face->apply_expression(
                person,
                std::span(seq->weights).subspan(std::size_t{f} * seq->channels, seq->channels),
                std::span(truth).subspan(f * stride, stride))
            .ok());
  const inference::ModelMeta& meta = testing::shared_assets().model->meta();
  auto accumulator = [&] {
    return inference::MetricAccumulator(face->vertex_count(), meta.lip_vertices, meta.upper_face,
                                        face->landmarks());
  };
  inference::MetricAccumulator ours = accumulator(), gt = accumulator();
  gt.add(truth, truth, person);
  ours.add(pred, truth, person);
  const double daemon_lip = ours.result(gt).lip_error_mm;

  ASSERT_EQ(eval->wait(120s), 0) << eval->err();
  // The first "lip_error_mm" of the (pretty-printed) JSON is the top level: sampling.
  std::string out = eval->out();
  out.erase(std::remove_if(out.begin(), out.end(), [](char ch) { return ch == ' ' || ch == '\n'; }),
            out.end());
  const double eval_lip = testing::json_number(out, "lip_error_mm");
  ASSERT_GT(eval_lip, 0) << eval->out();
  std::printf(
      "[ measured ] lip error of test/seq_000000: daemon %.4f mm, meshtalk-lab eval %.4f mm\n",
      daemon_lip, eval_lip);
  EXPECT_NEAR(daemon_lip, eval_lip, 0.1 * eval_lip);
  std::remove(ply.c_str());
}

}  // namespace
}  // namespace mt::daemon
