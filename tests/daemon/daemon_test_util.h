// Shared by the daemon suites: a Daemon on simulated devices in this process (DaemonRig), a
// reader of its segment through libmeshtalk-client (SegmentReader), and what both record.
#pragma once

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <span>
#include <string>
#include <thread>
#include <vector>

#include "meshtalk/client.h"
#include "meshtalk/shm_layout.h"
#include "mt/core/clock.h"
#include "mt/daemon/assets.h"
#include "mt/daemon/config.h"
#include "mt/daemon/daemon.h"
#include "mt/sim/fault_injecting_source.h"
#include "mt/sim/sim_audio_source.h"
#include "mt/sim/sim_gpio.h"
#include "mt/sim/sim_gpio_backdoor.h"
#include "mt/sim/wav_file.h"
#include "process_util.h"

namespace mt::daemon::testing {

// GPIO lines of the rigs (active high): the mute switch, the wear sensor, the LED.
inline constexpr unsigned kMuteLine = 0, kWearLine = 1, kLedLine = 2;

// `seconds` of the seeded speech-like babble (sim/signal.h), 16 kHz mono.
sim::AudioClip babble_clip(double seconds, uint64_t seed = 3);
sim::AudioClip silence_clip(double seconds);

// FNV-1a of the float bytes: proves that a reader's copy is the frame the daemon published.
uint64_t checksum(std::span<const float> positions);

// A configuration for the rigs: the float test model, a unique segment, no GPIO.
Config base_config(const std::string& tag);

// The assets of base_config(), loaded once per process (the model is shared, never reloaded).
const Assets& shared_assets();

struct FrameRecord {
  uint64_t number = 0;
  int64_t capture_ns = 0, publish_ns = 0;
  uint32_t flags = 0;
  uint64_t checksum = 0;
};

// What the daemon published, recorded by its on_publish hook (inference thread).
class FrameLog {
 public:
  explicit FrameLog(bool keep_positions = false) : keep_(keep_positions) {}
  std::function<void(const PublishedFrame&)> hook();
  std::vector<FrameRecord> frames() const;
  std::vector<std::vector<float>> positions() const;
  std::size_t size() const;
  // Waits (real time) until at least n frames are recorded; false on timeout.
  bool wait_for(std::size_t n, std::chrono::milliseconds timeout) const;
  // Runs `f` on every later frame, on the inference thread (before it is recorded).
  void set_tap(std::function<void(const PublishedFrame&)> f);

 private:
  bool keep_;
  mutable std::mutex mu_;
  std::vector<FrameRecord> frames_;
  std::vector<std::vector<float>> positions_;
  std::function<void(const PublishedFrame&)> tap_;
};

struct RigOptions {
  sim::AudioClip clip = babble_clip(4.0);
  bool loop = false;
  std::string faults;      // fault script wrapped around the simulated microphone
  bool gpio = false;       // a SimGpioChip: mute 0, wear 1, LED 2; worn and unmuted at start
  bool real_time = false;  // MonotonicClock instead of a fast-forward SimulatedClock
  bool lossless = true;    // the source inside a LosslessSource (progress.h; not in real time)
  bool keep_positions = false;
  std::function<void(Config&)> configure;                   // adjust the config before create()
  std::function<void(const char* thread)> on_thread_start;  // DaemonOptions::on_thread_start
  std::function<void(DaemonOptions&)> daemon_options;       // adjust the options before create()
  // Wraps the (possibly fault-injecting) source once more, e.g. with a witness.
  std::function<std::unique_ptr<hal::AudioSource>(std::unique_ptr<hal::AudioSource>)> wrap;
};

// A Daemon on simulated devices, in this process.
class DaemonRig {
 public:
  explicit DaemonRig(const std::string& tag, RigOptions options = {});
  ~DaemonRig();

  // create() + start(); the result of whichever failed.
  Status start();
  Daemon& sut() { return *sut_; }
  bool created() const { return sut_ != nullptr; }
  void destroy() { sut_.reset(); }
  FrameLog& log() { return log_; }
  const Config& config() const { return config_; }
  SimulatedClock& clock() { return clock_; }
  hal::AudioSource& source() { return *source_; }          // the outermost source
  sim::FaultInjectingSource* faults() { return faults_; }  // null without a fault script
  std::string segment() const { return config_.shm_name; }

  // GPIO (options.gpio): raw levels, active high.
  bool led() const;
  void set_mute(bool on);
  void set_worn(bool worn);

  // Polls (real time) until `pred` holds; false on timeout (testing::eventually).
  static bool eventually(const std::function<bool()>& pred,
                         std::chrono::milliseconds timeout = std::chrono::milliseconds(5000)) {
    return testing::eventually(pred, timeout);
  }

 private:
  RigOptions options_;
  Config config_;
  SimulatedClock clock_{SimulatedClock::Mode::kFastForward};
  std::shared_ptr<ProgressBoard> progress_;  // with RigOptions::lossless: the LosslessSource's
  FrameLog log_;
  hal::AudioSource* source_ = nullptr;
  sim::FaultInjectingSource* faults_ = nullptr;
  sim::SimGpioChip* chip_ = nullptr;
  std::unique_ptr<sim::SimGpioBackdoor> backdoor_;
  std::unique_ptr<Daemon> sut_;
  Devices devices_;
};

// Reads a segment on its own thread through libmeshtalk-client, every frame it can.
class SegmentReader {
 public:
  struct Seen {
    uint64_t number = 0;
    uint64_t checksum = 0;
    uint32_t flags = 0;
    std::vector<float> weights;  // the frame's weights (mt_client_wait_frame)
  };
  // Waits up to 5 s for the segment to exist, then reads until stop().
  explicit SegmentReader(std::string name);
  ~SegmentReader();
  void stop();
  std::vector<Seen> seen() const;
  // Blocks (real time, at most `timeout`) until the reader has copied frame `number` or a
  // later one: a test hook that paces a fast-forward daemon to its reader.
  bool wait_seen(uint64_t number, std::chrono::milliseconds timeout) const;
  uint64_t torn_retries() const { return torn_.load(); }
  bool attached() const { return attached_.load(); }
  std::vector<std::string> weight_names() const;  // the segment's, once attached
  mt_client_stats last_stats() const;

 private:
  void run();
  std::string name_;
  std::atomic<bool> stop_{false}, attached_{false};
  std::atomic<uint64_t> torn_{0};
  std::atomic<int64_t> last_{-1};
  mutable std::mutex mu_;
  std::vector<Seen> seen_;
  std::vector<std::string> weight_names_;
  mt_client_stats stats_{};
  std::thread thread_;
};

// Resident set size of this process, bytes (/proc/self/statm).
uint64_t rss_bytes();

}  // namespace mt::daemon::testing
