#include "daemon_test_util.h"

#include <unistd.h>

#include <cstdio>
#include <fstream>

#include "mt/sim/signal.h"

namespace mt::daemon::testing {
sim::AudioClip babble_clip(double seconds, uint64_t seed) {
  sim::AudioClip clip;
  clip.sample_rate = 16000;
  clip.channels = 1;
  clip.samples.resize(static_cast<std::size_t>(seconds * 16000));
  sim::make_babble(seed)->render(clip.samples.data(), clip.samples.size(), 16000, 1, 0);
  return clip;
}

sim::AudioClip silence_clip(double seconds) {
  sim::AudioClip clip;
  clip.sample_rate = 16000;
  clip.channels = 1;
  clip.samples.assign(static_cast<std::size_t>(seconds * 16000), 0.0f);
  return clip;
}

uint64_t checksum(std::span<const float> positions) {
  uint64_t h = 1469598103934665603ull;
  const auto* p = reinterpret_cast<const unsigned char*>(positions.data());
  for (std::size_t i = 0; i < positions.size_bytes(); ++i) {
    h ^= p[i];
    h *= 1099511628211ull;
  }
  return h;
}

Config base_config(const std::string& tag) {
  Config c;
  c.audio_source = "sim:test";
  c.model_path = kDeviceModel;  // what meshtalkd runs
  c.shm_name = unique_segment(tag);
  c.gpio = "none";
  c.log_level = "warn";
  return c;
}

const Assets& shared_assets() {
  static const Assets assets = [] {
    auto a = load_assets(base_config("assets"));
    if (!a.ok()) {
      ADD_FAILURE() << a.error().message();
      return Assets{};
    }
    return std::move(*a);
  }();
  return assets;
}

// ---- FrameLog ---------------------------------------------------------------------------------

std::function<void(const PublishedFrame&)> FrameLog::hook() {
  return [this](const PublishedFrame& f) {
    std::function<void(const PublishedFrame&)> tap;
    {
      std::lock_guard lock(mu_);
      tap = tap_;
    }
    if (tap) tap(f);
    std::lock_guard lock(mu_);
    frames_.push_back({f.frame_number, f.capture_ns, f.publish_ns, f.flags, checksum(f.positions)});
    if (keep_) positions_.emplace_back(f.positions.begin(), f.positions.end());
  };
}

std::vector<FrameRecord> FrameLog::frames() const {
  std::lock_guard lock(mu_);
  return frames_;
}

std::vector<std::vector<float>> FrameLog::positions() const {
  std::lock_guard lock(mu_);
  return positions_;
}

std::size_t FrameLog::size() const {
  std::lock_guard lock(mu_);
  return frames_.size();
}

bool FrameLog::wait_for(std::size_t n, std::chrono::milliseconds timeout) const {
  return DaemonRig::eventually([&] { return size() >= n; }, timeout);
}

void FrameLog::set_tap(std::function<void(const PublishedFrame&)> f) {
  std::lock_guard lock(mu_);
  tap_ = std::move(f);
}

// ---- DaemonRig --------------------------------------------------------------------------------

DaemonRig::DaemonRig(const std::string& tag, RigOptions options)
    : options_(std::move(options)), config_(base_config(tag)), log_(options_.keep_positions) {
  if (options_.gpio) config_.gpio = "sim";
  if (options_.configure) options_.configure(config_);
  Clock* clock = options_.real_time ? static_cast<Clock*>(&MonotonicClock::instance()) : &clock_;
  std::unique_ptr<hal::AudioSource> source = sim::SimAudioSource::from_clip(
      options_.clip, "test clip", {.clock = clock, .loop = options_.loop});
  if (!options_.faults.empty()) {
    auto script = sim::FaultScript::parse(options_.faults);
    EXPECT_TRUE(script.ok()) << script.error().message();
    auto f = std::make_unique<sim::FaultInjectingSource>(std::move(source), *script, clock);
    faults_ = f.get();
    source = std::move(f);
  }
  if (options_.wrap) source = options_.wrap(std::move(source));
  if (options_.lossless && !options_.real_time) {
    progress_ = std::make_shared<ProgressBoard>();
    source = std::make_unique<LosslessSource>(std::move(source), progress_, *clock);
  }
  source_ = source.get();
  devices_.audio = std::move(source);
  devices_.clock = clock;
  if (options_.gpio) {
    sim::SimGpioChip::Options o;
    o.name = "rig-gpio";
    o.num_lines = 8;
    o.idle_wait = sim::SimGpioChip::IdleWait::kBlock;  // on the real clock: see daemon.h "Clock"
    auto chip = sim::SimGpioChip::create(o);
    EXPECT_TRUE(chip.ok());
    chip_ = chip->get();
    backdoor_ = std::make_unique<sim::SimGpioBackdoor>(*chip_);
    EXPECT_TRUE(backdoor_->set_input(kWearLine, true).ok());  // worn
    devices_.gpio = std::move(*chip);
  }
}

DaemonRig::~DaemonRig() {
  sut_.reset();
  backdoor_.reset();
}

Status DaemonRig::start() {
  DaemonOptions o;
  o.progress = progress_;
  o.on_publish = log_.hook();
  o.on_thread_start = options_.on_thread_start;
  if (options_.daemon_options) options_.daemon_options(o);
  // The shared model, never loaded twice; the template as configured.
  auto assets = load_assets(config_, &shared_assets());
  if (!assets.ok()) return assets.error();
  auto d = Daemon::create(config_, std::move(*assets), std::move(devices_), std::move(o));
  if (!d.ok()) return d.error();
  sut_ = std::move(*d);
  return sut_->start();
}

bool DaemonRig::led() const {
  if (!backdoor_) return false;
  auto l = backdoor_->line(kLedLine);
  return l.ok() && l->raw_level;
}

void DaemonRig::set_mute(bool on) { ASSERT_TRUE(backdoor_->set_input(kMuteLine, on).ok()); }
void DaemonRig::set_worn(bool worn) { ASSERT_TRUE(backdoor_->set_input(kWearLine, worn).ok()); }

// ---- SegmentReader ----------------------------------------------------------------------------

SegmentReader::SegmentReader(std::string name)
    : name_(std::move(name)), thread_([this] { run(); }) {}

SegmentReader::~SegmentReader() { stop(); }

void SegmentReader::stop() {
  stop_ = true;
  if (thread_.joinable()) thread_.join();
}

std::vector<SegmentReader::Seen> SegmentReader::seen() const {
  std::lock_guard lock(mu_);
  return seen_;
}

bool SegmentReader::wait_seen(uint64_t number, std::chrono::milliseconds timeout) const {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (last_.load() < static_cast<int64_t>(number)) {
    if (std::chrono::steady_clock::now() > deadline || stop_.load()) return false;
    std::this_thread::yield();
  }
  return true;
}

std::vector<std::string> SegmentReader::weight_names() const {
  std::lock_guard lock(mu_);
  return weight_names_;
}

mt_client_stats SegmentReader::last_stats() const {
  std::lock_guard lock(mu_);
  return stats_;
}

void SegmentReader::run() {
  mt_client* c = nullptr;
  const int64_t deadline = monotonic_now_ns() + 5 * kNsPerSec;
  while (!stop_ && mt_client_open(name_.c_str(), &c, nullptr, 0) != MT_CLIENT_OK) {
    if (monotonic_now_ns() > deadline) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  if (c == nullptr) return;
  {
    std::lock_guard lock(mu_);
    for (uint32_t i = 0; i < mt_client_weight_count(c); ++i)
      weight_names_.emplace_back(mt_client_weight_name(c, i));
  }
  attached_ = true;
  std::vector<float> positions(std::size_t{mt_client_vertex_count(c)} * 3);
  std::vector<float> weights(mt_client_weight_count(c));
  uint64_t last = MT_CLIENT_ANY_FRAME;
  while (!stop_) {
    mt_frame_info info{};
    const int rc = mt_client_wait_frame(c, last, 50, positions.data(), positions.size(),
                                        weights.data(), weights.size(), &info);
    if (rc == MT_CLIENT_OK) {
      last = info.frame_number;
      last_.store(static_cast<int64_t>(last));
      std::lock_guard lock(mu_);
      seen_.push_back({info.frame_number, checksum(positions), info.flags, weights});
      (void)mt_client_stats_read(c, &stats_);
    } else if (rc != MT_CLIENT_E_TIMEOUT && rc != MT_CLIENT_E_NO_FRAME) {
      break;  // closed: the daemon is gone
    }
  }
  torn_ = mt_client_torn_retries(c);
  {
    std::lock_guard lock(mu_);
    (void)mt_client_stats_read(c, &stats_);
  }
  mt_client_close(c);
}

uint64_t rss_bytes() {
  std::ifstream f("/proc/self/statm");
  uint64_t size = 0, resident = 0;
  f >> size >> resident;
  return resident * static_cast<uint64_t>(::sysconf(_SC_PAGESIZE));
}

}  // namespace mt::daemon::testing
