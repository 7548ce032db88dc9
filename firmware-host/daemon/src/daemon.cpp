// Daemon life cycle, the control thread (policy, LED, signals, reloads, notifications) and the
// gpio thread. The capture thread is capture.cpp, the inference thread inference.cpp.
#include "mt/daemon/daemon.h"

#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <sys/eventfd.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cinttypes>
#include <cmath>
#include <cstdio>
#include <ostream>

#include "daemon_impl.h"
#include "meshtalk/shm_layout.h"
#include "mt/core/json.h"
#include "mt/core/log.h"
#include "mt/daemon/notify.h"
#include "mt/hostcommon/audio_spec.h"
#include "mt/hostcommon/gpio_spec.h"

namespace mt::daemon {
namespace {

constexpr int64_t kAckTimeoutNs = 2 * kNsPerSec;  // capture thread confirms it stopped reading
constexpr int64_t kGpioWaitNs = 100 * kNsPerMs;   // the gpio thread notices stop() this fast
// The stop path (daemon.h, "Stopping"): the capture thread's confirmation, then the reload and
// the inference thread, all within kControlStopNs, so that the control thread is done well
// before wait() gives up on the threads at kStopBoundNs.
constexpr int64_t kStopAckNs = 300 * kNsPerMs;
constexpr int64_t kControlStopNs = 1000 * kNsPerMs;
constexpr int kDaemonSignals[] = {SIGHUP, SIGINT, SIGTERM, SIGUSR1, SIGUSR2};

// Signals arrive through a self-pipe: the handler only write()s the signal number (async-
// signal-safe), the control thread reads it. Not a signalfd: that needs the signals blocked in
// every thread, and libraries start threads of their own before main() (OpenBLAS's pool),
// which would take SIGTERM with its default action and kill the daemon uncleanly.
std::atomic<int> g_signal_pipe{-1};

extern "C" void on_daemon_signal(int signo) {
  const int saved = errno;
  const int fd = g_signal_pipe.load(std::memory_order_relaxed);
  if (fd >= 0) {
    const auto byte = static_cast<unsigned char>(signo);
    (void)!::write(fd, &byte, 1);
  }
  errno = saved;
}

Status install_signal_handlers(int write_fd) {
  g_signal_pipe = write_fd;
  struct sigaction sa {};
  sa.sa_handler = on_daemon_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  for (int s : kDaemonSignals)
    if (::sigaction(s, &sa, nullptr) != 0)
      return errno_error("sigaction", std::to_string(s), errno);
  return Status::Ok();
}

void restore_signal_handlers() {
  struct sigaction sa {};
  sa.sa_handler = SIG_DFL;
  sigemptyset(&sa.sa_mask);
  for (int s : kDaemonSignals) (void)::sigaction(s, &sa, nullptr);
  g_signal_pipe = -1;
}

int64_t real_now() { return monotonic_now_ns(); }

// An Impl that an abandoned thread may still use (daemon.h, "Stopping"): kept reachable for
// ever, never destroyed.
void keep_forever(std::unique_ptr<Daemon::Impl> impl) {
  static std::mutex mu;
  static auto* kept = new std::vector<std::unique_ptr<Daemon::Impl>>();
  std::lock_guard lock(mu);
  kept->push_back(std::move(impl));
}

log::Level level_of(const std::string& name) {
  log::Level l = log::Level::kInfo;
  log::parse_level(name, &l);
  return l;
}

// What the daemon opens its source with: the model's rate, mono, the configured periods.
hal::AudioConfig audio_config_for(const Config& c, const inference::ModelMeta& meta) {
  hal::AudioConfig ac;
  ac.sample_rate = meta.sample_rate;
  ac.channels = 1;
  ac.period_ns = static_cast<int64_t>(c.period_ms) * kNsPerMs;
  ac.periods = c.periods;
  return ac;
}

}  // namespace

const char* daemon_state_name(DaemonState s) {
  switch (s) {
    case DaemonState::kStarting:
      return "starting";
    case DaemonState::kCapturing:
      return "capturing";
    case DaemonState::kUnavailable:
      return "microphone unavailable";
    case DaemonState::kMuted:
      return "muted";
    case DaemonState::kIdle:
      return "idle";
    case DaemonState::kStopping:
      return "stopping";
    case DaemonState::kStopped:
      return "stopped";
  }
  return "?";
}

int64_t thread_cpu_ns(clockid_t id) {
  timespec ts{};
  if (clock_gettime(id, &ts) != 0) return 0;
  return static_cast<int64_t>(ts.tv_sec) * kNsPerSec + ts.tv_nsec;
}

int64_t Daemon::Impl::inference_cpu_now() const {
  if (inference_cpu_set.load()) {
    const int64_t ns = thread_cpu_ns(inference_cpu.load());
    if (ns > 0) return ns;  // else the thread has ended
  }
  return inference_cpu_final_ns.load();
}

// ---- devices ----------------------------------------------------------------------------------

Expected<Devices> make_devices(const Config& c, Clock* clock) {
  Devices d;
  d.clock = clock;
  auto audio = hostcommon::make_audio_source(
      c.audio_source,
      {.loop = c.loop, .faults = c.faults, .alsa_config = c.alsa_config, .clock = clock});
  if (!audio.ok()) return audio.error().context("audio.source");
  d.audio = std::move(*audio);
  auto gpio = hostcommon::make_gpio_chip(
      c.gpio, {.min_lines = static_cast<unsigned>(
                   std::max({8, c.mute_line + 1, c.wear_line + 1, c.led_line + 1}))});
  if (!gpio.ok()) return gpio.error().context("gpio.chip");
  d.gpio = std::move(*gpio);
  return d;
}

Expected<std::string> check_everything(const Config& c) {
  MT_RETURN_IF_ERROR(validate(c));
  auto assets = load_assets(c);
  if (!assets.ok()) return assets.error();
  auto devices = make_devices(c);
  if (!devices.ok()) return devices.error();
  // A source that lives in this process is opened at the model's format, so that what only the
  // format can refuse (a tone above the Nyquist frequency) is found now; an ALSA PCM is not
  // opened, as a running daemon may hold it.
  if (c.audio_source.rfind("alsa:", 0) != 0) {
    if (Status s = devices->audio->open(audio_config_for(c, assets->model->meta())); !s.ok()) {
      Error e = s.error();
      return e.context("audio.source");
    }
    devices->audio->close();
  }
  if (devices->gpio) {
    const std::pair<const char*, int> lines[] = {{"gpio.mute_line", c.mute_line},
                                                 {"gpio.wear_line", c.wear_line},
                                                 {"gpio.led_line", c.led_line}};
    for (const auto& [name, offset] : lines)
      if (offset >= 0 && static_cast<unsigned>(offset) >= devices->gpio->line_count())
        return Error(Errc::kInvalidArgument, std::string(name) + " = " + std::to_string(offset) +
                                                 ": chip " + devices->gpio->name() + " has " +
                                                 std::to_string(devices->gpio->line_count()) +
                                                 " lines");
  }
  std::string gpio = devices->gpio ? devices->gpio->name() : "no GPIO";
  return "configuration OK: " + devices->audio->description() + " -> " + assets->describe() +
         " -> " + c.shm_name + " (" + std::to_string(assets->vertex_count()) + " vertices), " +
         gpio;
}

// ---- life cycle -------------------------------------------------------------------------------

Daemon::Impl::Impl(Config c, Assets a, Devices d, DaemonOptions o)
    : config(std::move(c)),
      assets(std::move(a)),
      devices(std::move(d)),
      clock(devices.clock != nullptr ? *devices.clock : MonotonicClock::instance()),
      options(std::move(o)),
      ring(256) {}

void Daemon::Impl::wake_control() {
  const uint64_t one = 1;
  if (control_fd.valid()) (void)!::write(control_fd.get(), &one, sizeof one);
}

void Daemon::Impl::wake_all() {
  if (stop_requested.load()) options.progress->stop();  // a LosslessSource waits no more
  work.ring();
  capture_bell.ring();
  wake_control();
  { std::lock_guard lock(exit_mu); }  // a wait() between its check and its sleep sees this
  exit_cv.notify_all();
}

void Daemon::Impl::thread_done(bool Impl::*flag) {
  {
    std::lock_guard lock(exit_mu);
    this->*flag = true;
  }
  exit_cv.notify_all();
}

bool Daemon::Impl::wait_done(bool Impl::*flag, int64_t deadline_ns) {
  std::unique_lock lock(exit_mu);
  while (!(this->*flag)) {
    const int64_t left = deadline_ns - real_now();
    if (left <= 0) return false;
    exit_cv.wait_for(lock, std::chrono::nanoseconds(left));
  }
  return true;
}

bool Daemon::Impl::join_by(std::thread& t, bool Impl::*flag, int64_t deadline_ns,
                           const char* name) {
  if (!t.joinable()) return true;
  if (wait_done(flag, deadline_ns)) {
    t.join();
    return true;
  }
  MT_LOG(kError) << "the " << name << " thread did not finish in time after the stop request; "
                 << "abandoning it (what it uses is kept, never freed)";
  t.detach();
  abandoned = true;
  return false;
}

void Daemon::Impl::fail(Error e) {
  {
    std::lock_guard lock(fatal_mu);
    if (!fatal) {
      MT_LOG(kError) << "fatal: " << e.message();
      fatal = std::move(e);
    }
  }
  stop_requested = true;
  wake_all();
}

InferenceSettings Daemon::Impl::settings_from(const Config& c, bool fell_back) const {
  InferenceSettings s;
  const int64_t period_ns = static_cast<int64_t>(c.period_ms) * kNsPerMs;
  s.budget_ns = std::max<int64_t>(
      static_cast<int64_t>(c.max_latency_ms) * kNsPerMs - model_delay_ns - period_ns,
      2 * std::max<int64_t>(period_ns, 10 * kNsPerMs));
  s.stall_ns = static_cast<int64_t>(c.stall_ms) * kNsPerMs;
  s.speech_rms = std::pow(10.0, c.speech_threshold_dbfs / 20.0);
  s.stats_interval_ns = static_cast<int64_t>(c.status_interval_ms) * kNsPerMs;
  s.fell_back = fell_back;
  return s;
}

Daemon::Daemon(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Expected<std::unique_ptr<Daemon>> Daemon::create(Config config, Assets assets, Devices devices,
                                                 DaemonOptions options) {
  MT_RETURN_IF_ERROR(validate(config));
  if (!devices.audio) return Error(Errc::kInvalidArgument, "meshtalkd: no audio source");
  if (!assets.model || assets.template_positions.empty())
    return Error(Errc::kInvalidArgument, "meshtalkd: no model or template loaded");
  auto impl = std::make_unique<Impl>(std::move(config), std::move(assets), std::move(devices),
                                     std::move(options));
  Impl& d = *impl;
  const Config& c = d.config;
  const inference::ModelMeta& meta = d.assets.model->meta();
  log::set_level(level_of(c.log_level));

  d.mute_mode = c.mute_mode;
  d.audio_config = audio_config_for(c, meta);
  d.model_fps = meta.fps;
  MT_RETURN_IF_ERROR(hal::validate(d.audio_config));
  if (!d.options.progress) d.options.progress = std::make_shared<ProgressBoard>();
  d.options.progress->attach([&d] { return d.fill_samples(); }, [&d] { d.work.ring(); });

  // The segment first: a second daemon on the same name stops here, before touching anything.
  shm::WriterOptions wo;
  wo.name = c.shm_name;
  wo.vertex_count = d.assets.vertex_count();
  wo.triangles = d.assets.triangles;
  wo.fps_num = static_cast<uint32_t>(meta.fps);
  wo.slot_count = static_cast<uint32_t>(c.slots);
  wo.group = c.group;
  auto writer = shm::Writer::create(wo);
  if (!writer.ok()) return writer.error();
  d.writer = std::move(*writer);
  d.segment_name = c.shm_name;
  d.segment_vertices = wo.vertex_count;

  if (hal::Gpio* g = d.devices.gpio.get()) {
    const int64_t debounce = static_cast<int64_t>(c.debounce_ms) * kNsPerMs;
    if (c.mute_line >= 0) {
      auto l = g->request_input(
          {static_cast<unsigned>(c.mute_line), c.mute_active_low, debounce, "meshtalkd mute"});
      if (!l.ok()) return l.error().context("gpio.mute_line");
      d.mute_line = *l;
    }
    if (c.wear_line >= 0) {
      auto l = g->request_input(
          {static_cast<unsigned>(c.wear_line), c.wear_active_low, debounce, "meshtalkd wear"});
      if (!l.ok()) return l.error().context("gpio.wear_line");
      d.wear_line = *l;
    }
    if (c.led_line >= 0) {
      auto l = g->request_output(
          {static_cast<unsigned>(c.led_line), c.led_active_low, false, "meshtalkd privacy LED"});
      if (!l.ok()) return l.error().context("gpio.led_line");
      d.led_line = *l;
    }
  }
  d.led_lit = !d.led_line.has_value();

  auto animator =
      inference::Animator::create(d.assets.model, d.assets.template_positions, {c.seed, c.argmax});
  if (!animator.ok()) return animator.error().context("model");
  d.model_delay_ns = (*animator)->latency_samples() * kNsPerSec / meta.sample_rate;
  d.initial_animator = std::move(*animator);
  d.initial_settings = d.settings_from(c, d.assets.fell_back);

  const int efd = ::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
  if (efd < 0) return errno_error("eventfd", "0", errno);
  d.control_fd = UniqueFd(efd);
  if (d.options.handle_signals) {
    if (g_signal_pipe.load() >= 0)
      return Error(Errc::kBusy, "meshtalkd: another Daemon of this process handles the signals");
    int fds[2];
    if (::pipe2(fds, O_CLOEXEC | O_NONBLOCK) != 0) return errno_error("pipe2", "O_NONBLOCK", errno);
    d.signal_fd = UniqueFd(fds[0]);
    d.signal_write_fd = UniqueFd(fds[1]);
    MT_RETURN_IF_ERROR(install_signal_handlers(fds[1]));
  }
  MT_LOG(kInfo) << "meshtalkd: " << d.devices.audio->description() << " -> " << d.assets.describe()
                << " -> " << c.shm_name << " (" << wo.vertex_count << " vertices, " << c.slots
                << " slots), "
                << (d.devices.gpio ? d.devices.gpio->name() : std::string("no GPIO"));
  return std::unique_ptr<Daemon>(new Daemon(std::move(impl)));
}

Status Daemon::start() {
  Impl& d = *impl_;
  if (d.started) return Error(Errc::kInvalidArgument, "meshtalkd: already started");
  d.started = true;
  d.capture_thread = std::thread([&d] {
    d.capture_main();
    d.thread_done(&Impl::capture_done);
  });
  d.inference_thread = std::thread([&d] {
    d.inference_main();
    d.thread_done(&Impl::inference_done);
  });
  if (d.devices.gpio) {
    d.gpio_thread = std::thread([&d] {
      d.gpio_main();
      d.thread_done(&Impl::gpio_done);
    });
  }
  d.control_thread = std::thread([&d] {
    d.control_main();
    d.thread_done(&Impl::control_done);
  });
  std::unique_lock lock(d.ready_mu);
  d.ready_cv.wait(lock, [&] { return d.ready || d.stop_requested.load(); });
  return Status::Ok();
}

Status Daemon::wait() {
  Impl& d = *impl_;
  if (d.started && !d.joined) {
    {
      std::unique_lock lock(d.exit_mu);
      d.exit_cv.wait(lock, [&] { return d.stop_requested.load() || d.control_done; });
    }
    // From here on every wait is bounded (daemon.h, "Stopping").
    const int64_t deadline = real_now() + kStopBoundNs;
    (void)d.join_by(d.control_thread, &Impl::control_done, deadline, "control");
    (void)d.join_by(d.capture_thread, &Impl::capture_done, deadline, "capture");
    if (!d.join_by(d.inference_thread, &Impl::inference_done, deadline, "inference"))
      d.inference_abandoned = true;
    if (!d.join_by(d.gpio_thread, &Impl::gpio_done, deadline, "gpio")) d.gpio_abandoned = true;
    d.joined = true;
  }
  std::lock_guard lock(d.fatal_mu);
  if (d.fatal) return *d.fatal;
  return Status::Ok();
}

void Daemon::stop() {
  impl_->stop_requested = true;
  impl_->wake_all();
}

Daemon::~Daemon() {
  stop();
  (void)wait();
  Impl& d = *impl_;
  if (d.signal_write_fd.valid()) restore_signal_handlers();
  if (d.devices.gpio && !d.gpio_abandoned) {
    if (d.led_line) (void)d.devices.gpio->set(*d.led_line, false);  // on every path
    d.devices.gpio->close();
  }
  if (!d.inference_abandoned) d.writer.reset();     // marks the segment closed and unlinks it
  if (d.options.progress) d.options.progress->detach();  // its callbacks refer to this daemon
  if (d.abandoned) keep_forever(std::move(impl_));  // a detached thread may still use it
}

const std::string& Daemon::segment_name() const { return impl_->segment_name; }

DaemonStats Daemon::stats() const { return impl_->snapshot(); }

DaemonStats Daemon::Impl::snapshot() const {
  const Impl& d = *this;
  DaemonStats s;
  s.state = d.state.load();
  s.frames_published = d.frames_published.load();
  s.frames_speech = d.frames_speech.load();
  s.frames_silence = d.frames_silence.load();
  s.frames_muted = d.frames_muted.load();
  s.frames_degraded = d.frames_degraded.load();
  s.samples_dropped = d.samples_dropped.load();
  s.frames_dropped = d.frames_spanned(s.samples_dropped);
  s.samples_discarded_unlit = d.unlit_samples.load();
  s.audio_overruns = d.overruns.load();
  s.device_losses = d.device_losses.load();
  s.animator_resets = d.animator_resets.load();
  s.reloads = d.reloads.load();
  s.reloads_refused = d.reloads_refused.load();
  s.latency_ms_p50 = d.latency_p50_ms.load();
  s.latency_ms_p99 = d.latency_p99_ms.load();
  s.fps = d.fps.load();
  s.led_on = d.led_on.load();
  s.muted = d.muted.load();
  s.worn = d.worn.load();
  s.inference_cpu_ns = d.inference_cpu_now();
  if (d.capture_cpu_set.load()) s.capture_cpu_ns = thread_cpu_ns(d.capture_cpu.load());
  if (d.control_cpu_set.load()) s.control_cpu_ns = thread_cpu_ns(d.control_cpu.load());
  s.segment_generation = d.writer ? d.writer->generation() : 0;
  {
    std::lock_guard lock(d.state_mu);
    s.model = d.assets.describe();
  }
  return s;
}

// ---- reload -----------------------------------------------------------------------------------

Status Daemon::reload(const Config& next) { return impl_->reload(next); }

Status Daemon::Impl::reload(const Config& next) {
  Impl& d = *this;
  std::lock_guard serial(d.reload_mu);
  auto refuse = [&](Error e) -> Status {
    d.reloads_refused.fetch_add(1);
    std::string running;
    {
      std::lock_guard lock(d.state_mu);
      running = d.assets.describe();
    }
    MT_LOG(kError) << "reload refused: " << e.message() << "; still running " << running;
    return e;
  };
  if (Status s = validate(next); !s.ok()) return refuse(s.error());
  Config current;
  Assets previous;
  {
    std::lock_guard lock(d.state_mu);
    current = d.config;
    previous = d.assets;
  }
  // Keys that need a restart keep their running values.
  Config merged = current;
  const std::vector<std::string> changed = changed_keys(current, next);
  for (const ConfigKey& k : config_keys()) {
    if (std::find(changed.begin(), changed.end(), k.dotted()) == changed.end()) continue;
    if (k.reloadable) {
      std::visit([&](auto member) { merged.*member = next.*member; }, k.field);
    } else {
      MT_LOG(kWarn) << "reload: " << k.dotted() << " changed; it takes effect at the next start";
    }
  }
  merged.config_file = next.config_file;

  auto loaded = load_assets(merged, &previous);
  if (!loaded.ok()) return refuse(loaded.error());
  if (loaded->vertex_count() != d.segment_vertices || loaded->triangles != previous.triangles)
    return refuse(Error(
        Errc::kInvalidArgument,
        "the new face (" + loaded->template_origin + ", " + std::to_string(loaded->vertex_count()) +
            " vertices) has another topology than the segment " + d.segment_name + " publishes (" +
            std::to_string(d.segment_vertices) + " vertices); restart meshtalkd to change it"));
  if (loaded->model->meta().fps != previous.model->meta().fps)
    return refuse(Error(Errc::kInvalidArgument,
                        "the new model animates at " + std::to_string(loaded->model->meta().fps) +
                            " fps, the segment at " + std::to_string(previous.model->meta().fps) +
                            "; restart meshtalkd to change it"));
  if (loaded->model->meta().sample_rate != d.audio_config.sample_rate)
    return refuse(Error(Errc::kInvalidArgument,
                        "the new model wants " + std::to_string(loaded->model->meta().sample_rate) +
                            " Hz audio; restart meshtalkd to change it"));
  auto swap = std::make_unique<PendingSwap>();
  const bool new_animator = loaded->model != previous.model ||
                            loaded->template_positions != previous.template_positions ||
                            merged.seed != current.seed || merged.argmax != current.argmax;
  if (new_animator) {
    auto animator = inference::Animator::create(loaded->model, loaded->template_positions,
                                                {merged.seed, merged.argmax});
    if (!animator.ok()) return refuse(animator.error().context("model"));
    swap->animator = std::move(*animator);
    swap->template_positions = loaded->template_positions;
  }
  swap->settings = d.settings_from(merged, loaded->fell_back);
  log::set_level(level_of(merged.log_level));
  const std::string described = loaded->describe();
  {
    std::lock_guard lock(d.state_mu);
    d.config = merged;
    d.assets = std::move(*loaded);
  }
  {
    std::lock_guard lock(d.pending_mu);
    d.pending = std::move(swap);
    d.has_pending = true;
  }
  d.work.ring();
  d.reloads.fetch_add(1);
  MT_LOG(kInfo) << "reloaded" << (next.config_file.empty() ? "" : " " + next.config_file) << ": "
                << described << (new_animator ? "" : " (model and face unchanged)");
  return Status::Ok();
}

// ---- control thread ---------------------------------------------------------------------------

Status Daemon::Impl::set_led(bool on) {
  if (!led_line) {
    led_on = false;
    return Status::Ok();
  }
  if (!on) led_lit = false;  // before the LED goes dark, no more audio is let through
  Status s = devices.gpio->set(*led_line, on);
  if (!s.ok()) {
    MT_LOG(kError) << "privacy LED: " << s.error().message();
    if (on) return s;  // an LED that cannot light: capture must not start
  }
  led_on = on;
  if (on) led_lit = true;
  return s;
}

void Daemon::Impl::start_capture() {
  if (capture_enabled.load()) return;
  if (Status s = set_led(true); !s.ok()) {
    Error e = s.error();
    fail(e.context("cannot light the privacy LED, refusing to capture"));
    return;
  }
  close_when_disabled = true;
  enabled_at_ns = clock.now_ns();
  capture_enabled = true;
  capture_bell.ring();
}

void Daemon::Impl::stop_capture(bool close, int64_t ack_timeout_ns) {
  if (capture_enabled.load()) {
    close_when_disabled = close;
    capture_enabled = false;
    capture_bell.ring();
  }
  // The LED goes off only once the capture thread has stopped reading.
  const int64_t deadline = real_now() + ack_timeout_ns;
  while (capture_active.load() && real_now() < deadline) {
    pollfd p{control_fd.get(), POLLIN, 0};
    (void)::poll(&p, 1, 10);
    uint64_t drained = 0;
    while (::read(control_fd.get(), &drained, sizeof drained) ==
           static_cast<ssize_t>(sizeof drained)) {
    }
  }
  if (capture_active.load()) {
    MT_LOG(kError) << "the capture thread did not stop reading within " << ack_timeout_ns / kNsPerMs
                   << " ms; the LED stays on until it does";
    return;
  }
  if (led_on.load()) (void)set_led(false);
}

void Daemon::Impl::apply_policy() {
  const bool is_worn = worn.load(), is_muted = muted.load();
  const InferenceMode want = !is_worn   ? InferenceMode::kIdle
                             : is_muted ? InferenceMode::kMuted
                                        : InferenceMode::kLive;
  if (want != InferenceMode::kLive) {
    const bool close = want == InferenceMode::kIdle || mute_mode == MuteMode::kClose;
    if (capture_enabled.load() || capture_active.load() || led_on.load())
      stop_capture(close, kAckTimeoutNs);
    if (close && !close_when_disabled.load()) {
      // Muted with the PCM left open (MuteMode::kStop), and now the headset is off: close it.
      close_when_disabled = true;
      capture_bell.ring();
    }
  }
  if (inference_mode.exchange(want) != want) {
    work.ring();
    MT_LOG(kInfo) << (want == InferenceMode::kIdle    ? "headset off: idle"
                      : want == InferenceMode::kMuted ? "muted: capture stopped, the face idles"
                                                      : "live: capturing");
  }
  if (want == InferenceMode::kLive) {
    if (!capture_enabled.load()) start_capture();
    // The LED follows the microphone: dark while it is gone, lit again when it is back.
    const bool gone = source_gone.load();
    if (gone && led_on.load()) (void)set_led(false);
    if (!gone && !led_on.load() && capture_enabled.load()) (void)set_led(true);
  }
  DaemonState s = DaemonState::kCapturing;
  if (stop_requested.load())
    s = DaemonState::kStopping;
  else if (want == InferenceMode::kIdle)
    s = DaemonState::kIdle;
  else if (want == InferenceMode::kMuted)
    s = DaemonState::kMuted;
  else if (source_gone.load() || inference_stalled.load())
    s = DaemonState::kUnavailable;
  state = s;
}

void Daemon::Impl::take_gpio_events() {
  std::deque<hal::GpioEvent> taken;
  {
    std::lock_guard lock(events_mu);
    taken.swap(events);
  }
  for (const hal::GpioEvent& e : taken) {
    if (mute_line && e.line == *mute_line) {
      muted = e.value;
      MT_LOG(kInfo) << "mute switch " << (e.value ? "on" : "off");
    } else if (wear_line && e.line == *wear_line) {
      worn = e.value;
      MT_LOG(kInfo) << "wear sensor: " << (e.value ? "worn" : "taken off");
    }
  }
}

void Daemon::Impl::handle_signals() {
  if (!signal_fd.valid()) return;
  unsigned char byte = 0;
  while (::read(signal_fd.get(), &byte, 1) == 1) {
    const int signo = byte;
    if (signo == SIGTERM || signo == SIGINT) {
      MT_LOG(kInfo) << "stopping on " << (signo == SIGTERM ? "SIGTERM" : "SIGINT");
      stop_requested = true;
      wake_all();
    } else if (signo == SIGHUP) {
      if (!options.reload_config) {
        MT_LOG(kWarn) << "SIGHUP: no configuration to reload";
        continue;
      }
      {
        std::lock_guard lock(reload_state_mu);
        if (reload_running) {  // the running reload reads the configuration once more after it
          reload_again = true;
          MT_LOG(kInfo)
              << "SIGHUP: a reload is in progress; the configuration is read again after it";
          continue;
        }
        reload_running = true;
      }
      MT_LOG(kInfo) << "SIGHUP: reloading";
      // Loading a model takes a while: it runs beside the policy, which must keep reacting
      // to the mute switch meanwhile.
      if (reload_thread.joinable()) reload_thread.join();  // a finished one
      {
        std::lock_guard lock(exit_mu);
        reload_done = false;
      }
      reload_thread = std::thread([this] {
        reload_worker();
        thread_done(&Impl::reload_done);
      });
    } else if (options.on_user_signal) {
      options.on_user_signal(signo);
    }
  }
}

void Daemon::Impl::reload_worker() {
  for (;;) {
    auto next = options.reload_config();
    if (!next.ok()) {
      reloads_refused.fetch_add(1);
      MT_LOG(kError) << "reload refused: " << next.error().message()
                     << "; keeping the running configuration";
    } else {
      (void)reload(*next);
    }
    std::lock_guard lock(reload_state_mu);
    if (!reload_again || stop_requested.load()) {
      reload_running = false;
      reload_again = false;
      return;
    }
    reload_again = false;
  }
}

bool Daemon::Impl::healthy() {
  const uint64_t c = capture_heartbeat.load(), i = inference_heartbeat.load();
  bool ok = true;
  if (capture_enabled.load() && c == last_capture_beat) ok = false;
  if (inference_mode.load() != InferenceMode::kIdle && i == last_inference_beat) ok = false;
  last_capture_beat = c;
  last_inference_beat = i;
  return ok && !stop_requested.load();
}

void Daemon::Impl::send_status(bool final) {
  // One snapshot for the systemd line and the JSON line, the one stats() gives.
  const DaemonStats st = snapshot();
  const DaemonState s = final ? DaemonState::kStopped : st.state;
  char text[160];
  switch (s) {
    case DaemonState::kCapturing:
      std::snprintf(text, sizeof text, "capturing, %.1f fps, p99 %.0f ms", st.fps,
                    st.latency_ms_p99);
      break;
    case DaemonState::kUnavailable:
      std::snprintf(text, sizeof text, "microphone unavailable, %.1f fps on silence", st.fps);
      break;
    case DaemonState::kMuted:
      std::snprintf(text, sizeof text, "muted, %.1f fps", st.fps);
      break;
    case DaemonState::kIdle:
      std::snprintf(text, sizeof text, "idle: headset not worn");
      break;
    default:
      std::snprintf(text, sizeof text, "%s", daemon_state_name(s));
      break;
  }
  notify_systemd(std::string("STATUS=") + text);
  if (options.json_status != nullptr) {
    JsonObject o;
    o.add("event", final ? "exit" : "status")
        .add("state", daemon_state_name(s))
        .add("frames", st.frames_published)
        .add("fps", st.fps)
        .add("frames_dropped", st.frames_dropped)
        .add("audio_overruns", st.audio_overruns)
        .add("device_losses", st.device_losses)
        .add("frames_degraded", st.frames_degraded)
        .add("frames_muted", st.frames_muted)
        .add("latency_ms_p50", st.latency_ms_p50)
        .add("latency_ms_p99", st.latency_ms_p99)
        .add("led", st.led_on)
        .add("muted", st.muted)
        .add("worn", st.worn)
        .add("reloads", st.reloads)
        .add("reloads_refused", st.reloads_refused)
        .add("inference_cpu_ms", static_cast<double>(st.inference_cpu_ns) / 1e6)
        .add("pid", static_cast<int64_t>(::getpid()));
    {
      std::lock_guard lock(fatal_mu);
      if (fatal) o.add("error", fatal->message());
    }
    *options.json_status << o.str() << std::endl;
  }
}

void Daemon::Impl::control_main() {
  clockid_t cid{};
  if (pthread_getcpuclockid(pthread_self(), &cid) == 0) {
    control_cpu = cid;
    control_cpu_set = true;
  }
  if (options.on_thread_start) options.on_thread_start("control");
  if (mute_line) {
    auto v = devices.gpio->get(*mute_line);
    if (v.ok()) muted = *v;
  }
  if (wear_line) {
    auto v = devices.gpio->get(*wear_line);
    if (v.ok()) worn = *v;
  }
  apply_policy();
  notify_systemd("READY=1");
  send_status(false);
  {
    std::lock_guard lock(ready_mu);
    ready = true;
  }
  ready_cv.notify_all();

  bool watchdog = false;
  int64_t interval_ns = 0;
  {
    std::lock_guard lock(state_mu);
    watchdog = config.watchdog;
    interval_ns = static_cast<int64_t>(config.status_interval_ms) * kNsPerMs;
  }
  const int64_t watchdog_ns = watchdog ? systemd_watchdog_ns() : 0;
  int64_t next_status = real_now() + interval_ns;
  int64_t next_watchdog = watchdog_ns > 0 ? real_now() + watchdog_ns / 2 : INT64_MAX;
  while (!stop_requested.load()) {
    const int64_t wake = std::min(next_status, next_watchdog);
    const int timeout_ms =
        static_cast<int>(std::clamp<int64_t>((wake - real_now()) / kNsPerMs + 1, 0, 1000));
    pollfd fds[2] = {{control_fd.get(), POLLIN, 0},
                     {signal_fd.valid() ? signal_fd.get() : -1, POLLIN, 0}};
    (void)::poll(fds, 2, timeout_ms);
    uint64_t drained = 0;
    while (::read(control_fd.get(), &drained, sizeof drained) ==
           static_cast<ssize_t>(sizeof drained)) {
    }
    handle_signals();
    take_gpio_events();
    if (stop_requested.load()) break;
    apply_policy();
    const int64_t now = real_now();
    if (now >= next_status) {
      {
        std::lock_guard lock(state_mu);
        interval_ns = static_cast<int64_t>(config.status_interval_ms) * kNsPerMs;
      }
      next_status = now + interval_ns;
      send_status(false);
    }
    if (now >= next_watchdog) {
      next_watchdog = now + watchdog_ns / 2;
      if (healthy()) {
        notify_systemd("WATCHDOG=1");
      } else {
        MT_LOG(kWarn) << "watchdog: a pipeline thread made no progress; not sending WATCHDOG=1";
      }
    }
  }
  state = DaemonState::kStopping;
  notify_systemd("STOPPING=1\nSTATUS=stopping");
  // Every wait from here is bounded (daemon.h, "Stopping"): a stuck capture thread, reload or
  // model delays the exit by kControlStopNs at most.
  const int64_t deadline = real_now() + kControlStopNs;
  stop_capture(true, kStopAckNs);
  if (led_on.load() || led_line) (void)set_led(false);
  // A reload still loading (a model that takes for ever) is abandoned; the Impl it uses is
  // kept (~Daemon).
  (void)join_by(reload_thread, &Impl::reload_done, deadline, "reload");
  // Wait for the pipeline before the last status line, so that it counts every frame (wait()
  // joins the thread).
  if (!wait_done(&Impl::inference_done, deadline))
    MT_LOG(kError) << "the inference thread is still in the model; the last status line counts "
                      "the frames published so far";
  send_status(true);
  state = DaemonState::kStopped;
}

void Daemon::Impl::gpio_main() {
  if (options.on_thread_start) options.on_thread_start("gpio");
  hal::Gpio& g = *devices.gpio;
  uint64_t errors = 0;
  while (!stop_requested.load()) {
    auto e = g.wait_event(kGpioWaitNs);
    if (!e.ok()) {
      if (errors++ == 0) MT_LOG(kError) << "GPIO: " << e.error().message();
      if (e.error().code() == Errc::kClosed) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      continue;
    }
    if (e->has_value()) {
      {
        std::lock_guard lock(events_mu);
        events.push_back(**e);
      }
      wake_control();
    }
  }
}

}  // namespace mt::daemon
