// The control and gpio threads. Contract: controller.h.
#include "controller.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <ostream>

#include "mt/core/json.h"
#include "mt/core/log.h"
#include "mt/daemon/notify.h"

namespace mt::daemon {
namespace {

constexpr int64_t kAckTimeoutNs = 2 * kNsPerSec;  // capture loop confirms it stopped reading
constexpr int64_t kGpioWaitNs = 100 * kNsPerMs;   // the gpio thread notices stop() this fast
// The stop path (daemon.h, "Stopping"): the capture loop's confirmation, then the reload and
// the inference loop, all within kControlStopNs, so that the control thread is done well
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

int64_t real_now() { return monotonic_now_ns(); }

void drain(int fd) {
  uint64_t drained = 0;
  while (::read(fd, &drained, sizeof drained) == static_cast<ssize_t>(sizeof drained)) {
  }
}

}  // namespace

void apply_log_level(const Config& c) {
  log::Level l = log::Level::kInfo;
  log::parse_level(c.log_level, &l);
  log::set_level(l);
}

Expected<GpioLines> request_lines(hal::Gpio* g, const Config& c) {
  GpioLines lines;
  if (g == nullptr) return lines;
  const int64_t debounce = static_cast<int64_t>(c.debounce_ms) * kNsPerMs;
  if (c.mute_line >= 0) {
    auto l = g->request_input(
        {static_cast<unsigned>(c.mute_line), c.mute_active_low, debounce, "meshtalkd mute"});
    if (!l.ok()) return l.error().context("gpio.mute_line");
    lines.mute = *l;
  }
  if (c.wear_line >= 0) {
    auto l = g->request_input(
        {static_cast<unsigned>(c.wear_line), c.wear_active_low, debounce, "meshtalkd wear"});
    if (!l.ok()) return l.error().context("gpio.wear_line");
    lines.wear = *l;
  }
  if (c.led_line >= 0) {
    auto l = g->request_output(
        {static_cast<unsigned>(c.led_line), c.led_active_low, false, "meshtalkd privacy LED"});
    if (!l.ok()) return l.error().context("gpio.led_line");
    lines.led = *l;
  }
  return lines;
}

Controller::Controller(Shared& shared, Config config, Assets assets, hal::Gpio* gpio,
                       GpioLines lines, std::string segment_name, uint32_t segment_vertices,
                       int64_t model_delay_ns)
    : s_(shared),
      config_(std::move(config)),
      assets_(std::move(assets)),
      gpio_(gpio),
      lines_(lines),
      mute_mode_(config_.mute_mode),
      segment_name_(std::move(segment_name)),
      segment_vertices_(segment_vertices),
      model_delay_ns_(model_delay_ns) {
  s_.led_lit = !lines_.led.has_value();
}

Status Controller::install_signal_handlers() {
  if (g_signal_pipe.load() >= 0)
    return Error(Errc::kBusy, "meshtalkd: another Daemon of this process handles the signals");
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC | O_NONBLOCK) != 0) return errno_error("pipe2", "O_NONBLOCK", errno);
  signal_fd_ = UniqueFd(fds[0]);
  signal_write_fd_ = UniqueFd(fds[1]);
  g_signal_pipe = fds[1];
  struct sigaction sa {};
  sa.sa_handler = on_daemon_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = SA_RESTART;
  for (int s : kDaemonSignals) {
    if (::sigaction(s, &sa, nullptr) != 0) {
      const int err = errno;
      restore_signal_handlers();
      return errno_error("sigaction", std::to_string(s), err);
    }
  }
  return Status::Ok();
}

void Controller::restore_signal_handlers() {
  if (!signal_write_fd_.valid()) return;
  struct sigaction sa {};
  sa.sa_handler = SIG_DFL;
  sigemptyset(&sa.sa_mask);
  for (int s : kDaemonSignals) (void)::sigaction(s, &sa, nullptr);
  g_signal_pipe = -1;
}

InferenceSettings Controller::settings(const Config& c, bool fell_back) const {
  InferenceSettings s;
  const int64_t period_ns = static_cast<int64_t>(c.period_ms) * kNsPerMs;
  s.budget_ns = std::max<int64_t>(
      static_cast<int64_t>(c.max_latency_ms) * kNsPerMs - model_delay_ns_ - period_ns,
      2 * std::max<int64_t>(period_ns, 10 * kNsPerMs));
  s.stall_ns = static_cast<int64_t>(c.stall_ms) * kNsPerMs;
  s.speech_rms = std::pow(10.0, c.speech_threshold_dbfs / 20.0);
  s.stats_interval_ns = static_cast<int64_t>(c.status_interval_ms) * kNsPerMs;
  s.fell_back = fell_back;
  return s;
}

InferenceSettings Controller::initial_settings() const {
  std::lock_guard lock(state_mu_);
  return settings(config_, assets_.fell_back);
}

void Controller::wait_ready() {
  std::unique_lock lock(ready_mu_);
  ready_cv_.wait(lock, [&] { return ready_ || s_.stop_requested.load(); });
}

DaemonStats Controller::snapshot() const {
  const DaemonStatus& d = s_.status;
  DaemonStats s;
  s.state = d.state.load();
  s.frames_published = d.frames_published.load();
  s.frames_speech = d.frames_speech.load();
  s.frames_silence = d.frames_silence.load();
  s.frames_muted = d.frames_muted.load();
  s.frames_degraded = d.frames_degraded.load();
  s.samples_dropped = d.samples_dropped.load();
  s.frames_dropped = s_.frames_spanned(s.samples_dropped);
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
  s.output_sent = d.output_sent.load();
  s.output_dropped = d.output_dropped.load();
  s.inference_cpu_ns = d.inference_cpu.now_ns();
  s.capture_cpu_ns = d.capture_cpu.now_ns();
  s.control_cpu_ns = d.control_cpu.now_ns();
  s.segment_generation = s_.writer ? s_.writer->generation() : 0;
  {
    std::lock_guard lock(state_mu_);
    s.model = assets_.describe();
  }
  return s;
}

// ---- reload -----------------------------------------------------------------------------------

Status Controller::reload(const Config& next) {
  std::lock_guard serial(reload_mu_);
  auto refuse = [&](Error e) -> Status {
    s_.status.reloads_refused.fetch_add(1);
    std::string running;
    {
      std::lock_guard lock(state_mu_);
      running = assets_.describe();
    }
    MT_LOG(kError) << "reload refused: " << e.message() << "; still running " << running;
    return e;
  };
  if (Status s = validate(next); !s.ok()) return refuse(s.error());
  Config current;
  Assets previous;
  {
    std::lock_guard lock(state_mu_);
    current = config_;
    previous = assets_;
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
  if (loaded->vertex_count() != segment_vertices_ || loaded->triangles != previous.triangles)
    return refuse(Error(
        Errc::kInvalidArgument,
        "the new face (" + loaded->template_origin + ", " + std::to_string(loaded->vertex_count()) +
            " vertices) has another topology than the segment " + segment_name_ + " publishes (" +
            std::to_string(segment_vertices_) + " vertices); restart meshtalkd to change it"));
  if (loaded->model->meta().fps != previous.model->meta().fps)
    return refuse(Error(Errc::kInvalidArgument,
                        "the new model animates at " + std::to_string(loaded->model->meta().fps) +
                            " fps, the segment at " + std::to_string(previous.model->meta().fps) +
                            "; restart meshtalkd to change it"));
  if (loaded->model->meta().sample_rate != s_.audio_config.sample_rate)
    return refuse(Error(Errc::kInvalidArgument,
                        "the new model wants " + std::to_string(loaded->model->meta().sample_rate) +
                            " Hz audio; restart meshtalkd to change it"));
  auto swap = std::make_unique<PendingSwap>();
  const bool same_expressions = loaded->expressions == previous.expressions ||
                                (loaded->expressions && previous.expressions &&
                                 *loaded->expressions == *previous.expressions);
  const bool new_animator = loaded->model != previous.model ||
                            loaded->template_positions != previous.template_positions ||
                            !same_expressions || merged.seed != current.seed ||
                            merged.argmax != current.argmax;
  if (new_animator) {
    auto animator = inference::Animator::create(loaded->model, loaded->template_positions,
                                                {merged.seed, merged.argmax});
    if (!animator.ok()) return refuse(animator.error().context("model"));
    swap->animator = std::move(*animator);
    swap->template_positions = loaded->template_positions;
    if (loaded->expressions) {
      auto w = FrameWeights::create(*loaded->expressions, loaded->template_positions);
      if (!w.ok())
        return refuse(w.error().context("blendshape weights (" + loaded->expressions_origin + ")"));
      swap->weights = std::move(*w);
    }
  }
  const bool segment_weights = s_.writer && s_.writer->weight_count() > 0;
  if (segment_weights && !loaded->expressions)
    MT_LOG(kWarn) << "reload: no expression shapes now; the segment's weights stay zero until a "
                     "restart drops them";
  if (!segment_weights && loaded->expressions)
    MT_LOG(kWarn) << "reload: expression shapes now; the segment carries weights from the next "
                     "start";
  {
    std::vector<std::string> names;
    if (s_.writer && s_.writer->weight_count() > 0) names = FrameWeights::names();
    auto senders = FrameSenders::create(merged, names, s_.model_fps);
    if (!senders.ok()) return refuse(senders.error());
    swap->senders = std::move(*senders);
  }
  swap->settings = settings(merged, loaded->fell_back);
  apply_log_level(merged);
  const std::string described = loaded->describe();
  {
    std::lock_guard lock(state_mu_);
    config_ = merged;
    assets_ = std::move(*loaded);
  }
  {
    std::lock_guard lock(s_.pending_mu);
    s_.pending = std::move(swap);
    s_.has_pending = true;
  }
  s_.work.ring();
  s_.status.reloads.fetch_add(1);
  MT_LOG(kInfo) << "reloaded" << (next.config_file.empty() ? "" : " " + next.config_file) << ": "
                << described << (new_animator ? "" : " (model and face unchanged)");
  return Status::Ok();
}

void Controller::reload_worker() {
  for (;;) {
    auto next = s_.options.reload_config();
    if (!next.ok()) {
      s_.status.reloads_refused.fetch_add(1);
      MT_LOG(kError) << "reload refused: " << next.error().message()
                     << "; keeping the running configuration";
    } else {
      (void)reload(*next);
    }
    std::lock_guard lock(reload_state_mu_);
    if (!reload_again_ || s_.stop_requested.load()) {
      reload_running_ = false;
      reload_again_ = false;
      return;
    }
    reload_again_ = false;
  }
}

// ---- policy -----------------------------------------------------------------------------------

Status Controller::set_led(bool on) {
  DaemonStatus& st = s_.status;
  if (!lines_.led) {
    st.led_on = false;
    return Status::Ok();
  }
  if (!on) s_.led_lit = false;  // before the LED goes dark, no more audio is let through
  Status s = gpio_->set(*lines_.led, on);
  if (!s.ok()) {
    MT_LOG(kError) << "privacy LED: " << s.error().message();
    if (on) return s;  // an LED that cannot light: capture must not start
  }
  st.led_on = on;
  if (on) s_.led_lit = true;
  return s;
}

void Controller::start_capture() {
  if (s_.capture_enabled.load()) return;
  if (Status s = set_led(true); !s.ok()) {
    Error e = s.error();
    s_.fail(e.context("cannot light the privacy LED, refusing to capture"));
    return;
  }
  s_.close_when_disabled = true;
  s_.enabled_at_ns = s_.clock.now_ns();
  s_.capture_enabled = true;
  s_.capture_bell.ring();
}

void Controller::stop_capture(bool close, int64_t ack_timeout_ns) {
  if (s_.capture_enabled.load()) {
    s_.close_when_disabled = close;
    s_.capture_enabled = false;
    s_.capture_bell.ring();
  }
  // The LED goes off only once the capture loop has stopped reading.
  const int64_t deadline = real_now() + ack_timeout_ns;
  while (s_.status.capture_active.load() && real_now() < deadline) {
    pollfd p{s_.control_fd.get(), POLLIN, 0};
    (void)::poll(&p, 1, 10);
    drain(s_.control_fd.get());
  }
  if (s_.status.capture_active.load()) {
    MT_LOG(kError) << "the capture thread did not stop reading within " << ack_timeout_ns / kNsPerMs
                   << " ms; the LED stays on until it does";
    return;
  }
  if (s_.status.led_on.load()) (void)set_led(false);
}

void Controller::apply_policy() {
  DaemonStatus& st = s_.status;
  const bool is_worn = st.worn.load(), is_muted = st.muted.load();
  const InferenceMode want = !is_worn   ? InferenceMode::kIdle
                             : is_muted ? InferenceMode::kMuted
                                        : InferenceMode::kLive;
  if (want != InferenceMode::kLive) {
    const bool close = want == InferenceMode::kIdle || mute_mode_ == MuteMode::kClose;
    if (s_.capture_enabled.load() || st.capture_active.load() || st.led_on.load())
      stop_capture(close, kAckTimeoutNs);
    if (close && !s_.close_when_disabled.load()) {
      // Muted with the PCM left open (MuteMode::kStop), and now the headset is off: close it.
      s_.close_when_disabled = true;
      s_.capture_bell.ring();
    }
  }
  if (s_.inference_mode.exchange(want) != want) {
    s_.work.ring();
    MT_LOG(kInfo) << (want == InferenceMode::kIdle    ? "headset off: idle"
                      : want == InferenceMode::kMuted ? "muted: capture stopped, the face idles"
                                                      : "live: capturing");
  }
  if (want == InferenceMode::kLive) {
    if (!s_.capture_enabled.load()) start_capture();
    // The LED follows the microphone: dark while it is gone, lit again when it is back.
    const bool gone = st.source_gone.load();
    if (gone && st.led_on.load()) (void)set_led(false);
    if (!gone && !st.led_on.load() && s_.capture_enabled.load()) (void)set_led(true);
  }
  DaemonState s = DaemonState::kCapturing;
  if (s_.stop_requested.load())
    s = DaemonState::kStopping;
  else if (want == InferenceMode::kIdle)
    s = DaemonState::kIdle;
  else if (want == InferenceMode::kMuted)
    s = DaemonState::kMuted;
  else if (st.source_gone.load() || st.inference_stalled.load())
    s = DaemonState::kUnavailable;
  st.state = s;
}

void Controller::take_gpio_events() {
  std::deque<hal::GpioEvent> taken;
  {
    std::lock_guard lock(events_mu_);
    taken.swap(events_);
  }
  for (const hal::GpioEvent& e : taken) {
    if (lines_.mute && e.line == *lines_.mute) {
      s_.status.muted = e.value;
      MT_LOG(kInfo) << "mute switch " << (e.value ? "on" : "off");
    } else if (lines_.wear && e.line == *lines_.wear) {
      s_.status.worn = e.value;
      MT_LOG(kInfo) << "wear sensor: " << (e.value ? "worn" : "taken off");
    }
  }
}

void Controller::handle_signals() {
  if (!signal_fd_.valid()) return;
  unsigned char byte = 0;
  while (::read(signal_fd_.get(), &byte, 1) == 1) {
    const int signo = byte;
    if (signo == SIGTERM || signo == SIGINT) {
      MT_LOG(kInfo) << "stopping on " << (signo == SIGTERM ? "SIGTERM" : "SIGINT");
      s_.stop_requested = true;
      s_.wake_all();
    } else if (signo == SIGHUP) {
      if (!s_.options.reload_config) {
        MT_LOG(kWarn) << "SIGHUP: no configuration to reload";
        continue;
      }
      {
        std::lock_guard lock(reload_state_mu_);
        if (reload_running_) {  // the running reload reads the configuration once more after it
          reload_again_ = true;
          MT_LOG(kInfo)
              << "SIGHUP: a reload is in progress; the configuration is read again after it";
          continue;
        }
        reload_running_ = true;
      }
      MT_LOG(kInfo) << "SIGHUP: reloading";
      // Loading a model takes a while: it runs beside the policy, which must keep reacting
      // to the mute switch meanwhile.
      if (reload_thread_.joinable()) reload_thread_.join();  // a finished one
      s_.exits.reset(DaemonThread::kReload);
      reload_thread_ = std::thread([this] {
        reload_worker();
        s_.exits.done(DaemonThread::kReload);
      });
    } else if (s_.options.on_user_signal) {
      s_.options.on_user_signal(signo);
    }
  }
}

bool Controller::healthy() {
  const uint64_t c = s_.status.capture_heartbeat.load(), i = s_.status.inference_heartbeat.load();
  bool ok = true;
  if (s_.capture_enabled.load() && c == last_capture_beat_) ok = false;
  if (s_.inference_mode.load() != InferenceMode::kIdle && i == last_inference_beat_) ok = false;
  last_capture_beat_ = c;
  last_inference_beat_ = i;
  return ok && !s_.stop_requested.load();
}

void Controller::send_status(bool final) {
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
  if (s_.options.json_status != nullptr) {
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
        .add("output_sent", st.output_sent)
        .add("output_dropped", st.output_dropped)
        .add("inference_cpu_ms", static_cast<double>(st.inference_cpu_ns) / 1e6)
        .add("pid", static_cast<int64_t>(::getpid()));
    if (const std::optional<Error> fatal = s_.fatal_error()) o.add("error", fatal->message());
    *s_.options.json_status << o.str() << std::endl;
  }
}

// ---- threads ----------------------------------------------------------------------------------

void Controller::run() {
  DaemonStatus& st = s_.status;
  st.control_cpu.start();
  if (s_.options.on_thread_start) s_.options.on_thread_start("control");
  if (lines_.mute) {
    auto v = gpio_->get(*lines_.mute);
    if (v.ok()) st.muted = *v;
  }
  if (lines_.wear) {
    auto v = gpio_->get(*lines_.wear);
    if (v.ok()) st.worn = *v;
  }
  apply_policy();
  notify_systemd("READY=1");
  send_status(false);
  {
    std::lock_guard lock(ready_mu_);
    ready_ = true;
  }
  ready_cv_.notify_all();

  bool watchdog = false;
  int64_t interval_ns = 0;
  {
    std::lock_guard lock(state_mu_);
    watchdog = config_.watchdog;
    interval_ns = static_cast<int64_t>(config_.status_interval_ms) * kNsPerMs;
  }
  const int64_t watchdog_ns = watchdog ? systemd_watchdog_ns() : 0;
  int64_t next_status = real_now() + interval_ns;
  int64_t next_watchdog = watchdog_ns > 0 ? real_now() + watchdog_ns / 2 : INT64_MAX;
  while (!s_.stop_requested.load()) {
    const int64_t wake = std::min(next_status, next_watchdog);
    const int timeout_ms =
        static_cast<int>(std::clamp<int64_t>((wake - real_now()) / kNsPerMs + 1, 0, 1000));
    pollfd fds[2] = {{s_.control_fd.get(), POLLIN, 0},
                     {signal_fd_.valid() ? signal_fd_.get() : -1, POLLIN, 0}};
    (void)::poll(fds, 2, timeout_ms);
    drain(s_.control_fd.get());
    handle_signals();
    take_gpio_events();
    if (s_.stop_requested.load()) break;
    apply_policy();
    const int64_t now = real_now();
    if (now >= next_status) {
      {
        std::lock_guard lock(state_mu_);
        interval_ns = static_cast<int64_t>(config_.status_interval_ms) * kNsPerMs;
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
  stop_sequence();
  st.control_cpu.finish();
}

void Controller::stop_sequence() {
  s_.status.state = DaemonState::kStopping;
  notify_systemd("STOPPING=1\nSTATUS=stopping");
  // Every wait from here is bounded (daemon.h, "Stopping"): a stuck capture loop, reload or
  // model delays the exit by kControlStopNs at most.
  const int64_t deadline = real_now() + kControlStopNs;
  stop_capture(true, kStopAckNs);
  if (s_.status.led_on.load() || lines_.led) (void)set_led(false);
  // A reload still loading (a model that takes for ever) is abandoned; what it uses is kept
  // (~Daemon).
  (void)s_.exits.join_by(reload_thread_, DaemonThread::kReload, deadline, "reload");
  // Wait for the inference loop before the last status line, so that it counts every frame
  // (wait() joins the thread).
  if (!s_.exits.wait(DaemonThread::kInference, deadline))
    MT_LOG(kError) << "the inference thread is still in the model; the last status line counts "
                      "the frames published so far";
  send_status(true);
  s_.status.state = DaemonState::kStopped;
}

void Controller::run_gpio() {
  if (s_.options.on_thread_start) s_.options.on_thread_start("gpio");
  uint64_t errors = 0;
  while (!s_.stop_requested.load()) {
    auto e = gpio_->wait_event(kGpioWaitNs);
    if (!e.ok()) {
      if (errors++ == 0) MT_LOG(kError) << "GPIO: " << e.error().message();
      if (e.error().code() == Errc::kClosed) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      continue;
    }
    if (e->has_value()) {
      {
        std::lock_guard lock(events_mu_);
        events_.push_back(**e);
      }
      s_.wake_control();
    }
  }
}

}  // namespace mt::daemon
