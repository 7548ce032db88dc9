// The Daemon's life cycle: it makes the three loops (capture_loop.h, inference_loop.h,
// controller.h) around one Shared (shared.h), starts their threads and stops them, bounded.
#include "mt/daemon/daemon.h"

#include <sys/eventfd.h>

#include <algorithm>

#include "capture_loop.h"
#include "controller.h"
#include "inference_loop.h"
#include "mt/core/log.h"
#include "mt/hostcommon/audio_spec.h"
#include "mt/hostcommon/gpio_spec.h"

namespace mt::daemon {
namespace {

// An Impl that an abandoned thread may still use (daemon.h, "Stopping"): kept reachable for
// ever, never destroyed.
void keep_forever(std::unique_ptr<Daemon::Impl> impl) {
  static std::mutex mu;
  static auto* kept = new std::vector<std::unique_ptr<Daemon::Impl>>();
  std::lock_guard lock(mu);
  kept->push_back(std::move(impl));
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
  std::vector<std::string> weight_names;
  if (assets->expressions) weight_names = FrameWeights::names();
  auto senders = FrameSenders::create(c, weight_names, assets->model->meta().fps);
  if (!senders.ok()) return senders.error();
  std::string gpio = devices->gpio ? devices->gpio->name() : "no GPIO";
  const std::string outputs = (*senders)->describe();
  return "configuration OK: " + devices->audio->description() + " -> " + assets->describe() +
         " -> " + c.shm_name + " (" + std::to_string(assets->vertex_count()) + " vertices, " +
         std::to_string(weight_names.size()) + " weights)" +
         (outputs.empty() ? "" : " -> " + outputs) + ", " + gpio;
}

// ---- life cycle -------------------------------------------------------------------------------

struct Daemon::Impl {
  Impl(Devices d, Clock& clock, DaemonOptions o, hal::AudioConfig ac, int fps)
      : devices(std::move(d)), shared(clock, std::move(o), ac, fps) {}

  Devices devices;  // the source is the capture loop's, the chip the controller's
  Shared shared;
  std::unique_ptr<Controller> controller;
  std::unique_ptr<CaptureLoop> capture;
  std::unique_ptr<InferenceLoop> inference;
  bool started = false, joined = false;
  bool inference_abandoned = false, gpio_abandoned = false;
  std::thread capture_thread, inference_thread, control_thread, gpio_thread;
};

Daemon::Daemon(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Expected<std::unique_ptr<Daemon>> Daemon::create(Config config, Assets assets, Devices devices,
                                                 DaemonOptions options) {
  MT_RETURN_IF_ERROR(validate(config));
  if (!devices.audio) return Error(Errc::kInvalidArgument, "meshtalkd: no audio source");
  if (!assets.model || assets.template_positions.empty())
    return Error(Errc::kInvalidArgument, "meshtalkd: no model or template loaded");
  const Config& c = config;
  const std::shared_ptr<const inference::Model> model = assets.model;
  const inference::ModelMeta& meta = model->meta();
  apply_log_level(c);
  const hal::AudioConfig audio_config = audio_config_for(c, meta);
  MT_RETURN_IF_ERROR(hal::validate(audio_config));
  if (!options.progress) options.progress = std::make_shared<ProgressBoard>();
  Clock& clock = devices.clock != nullptr ? *devices.clock : MonotonicClock::instance();
  auto impl =
      std::make_unique<Impl>(std::move(devices), clock, std::move(options), audio_config, meta.fps);
  Impl& d = *impl;
  Shared& s = d.shared;

  // The segment first: a second daemon on the same name stops here, before touching anything.
  shm::WriterOptions wo;
  wo.name = c.shm_name;
  wo.vertex_count = assets.vertex_count();
  wo.triangles = assets.triangles;
  wo.fps_num = static_cast<uint32_t>(meta.fps);
  wo.slot_count = static_cast<uint32_t>(c.slots);
  wo.group = c.group;
  if (assets.expressions) wo.weight_names = FrameWeights::names();
  auto writer = shm::Writer::create(wo);
  if (!writer.ok()) return writer.error();
  s.writer = std::move(*writer);

  auto senders = FrameSenders::create(c, wo.weight_names, meta.fps);
  if (!senders.ok()) return senders.error();
  auto lines = request_lines(d.devices.gpio.get(), c);
  if (!lines.ok()) return lines.error();
  auto animator =
      inference::Animator::create(assets.model, assets.template_positions, {c.seed, c.argmax});
  if (!animator.ok()) return animator.error().context("model");
  const int64_t model_delay_ns = (*animator)->latency_samples() * kNsPerSec / meta.sample_rate;
  std::unique_ptr<FrameWeights> weights;
  if (assets.expressions) {
    auto w = FrameWeights::create(*assets.expressions, assets.template_positions);
    if (!w.ok()) return w.error().context("blendshape weights (" + assets.expressions_origin + ")");
    weights = std::move(*w);
  }
  std::vector<float> template_positions = assets.template_positions;
  const std::string described = assets.describe();
  d.controller = std::make_unique<Controller>(s, config, std::move(assets), d.devices.gpio.get(),
                                              *lines, c.shm_name, wo.vertex_count, model_delay_ns);
  d.capture = std::make_unique<CaptureLoop>(s, *d.devices.audio);
  d.inference = std::make_unique<InferenceLoop>(
      s, std::move(*animator), std::move(template_positions), std::move(weights),
      std::move(*senders), d.controller->initial_settings());

  const int efd = ::eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
  if (efd < 0) return errno_error("eventfd", "0", errno);
  s.control_fd = UniqueFd(efd);
  if (s.options.handle_signals) MT_RETURN_IF_ERROR(d.controller->install_signal_handlers());
  // Last: from here the board calls into this daemon, until ~Daemon detaches it.
  s.options.progress->attach([&s] { return s.fill_samples(); }, [&s] { s.work.ring(); });
  MT_LOG(kInfo) << "meshtalkd: " << d.devices.audio->description() << " -> " << described << " -> "
                << c.shm_name << " (" << wo.vertex_count << " vertices, " << c.slots << " slots), "
                << (d.devices.gpio ? d.devices.gpio->name() : std::string("no GPIO"));
  return std::unique_ptr<Daemon>(new Daemon(std::move(impl)));
}

Status Daemon::start() {
  Impl& d = *impl_;
  if (d.started) return Error(Errc::kInvalidArgument, "meshtalkd: already started");
  d.started = true;
  ThreadExits& exits = d.shared.exits;
  d.capture_thread = std::thread([&d, &exits] {
    d.capture->run();
    exits.done(DaemonThread::kCapture);
  });
  d.inference_thread = std::thread([&d, &exits] {
    d.inference->run();
    exits.done(DaemonThread::kInference);
  });
  if (d.devices.gpio) {
    d.gpio_thread = std::thread([&d, &exits] {
      d.controller->run_gpio();
      exits.done(DaemonThread::kGpio);
    });
  }
  d.control_thread = std::thread([&d, &exits] {
    d.controller->run();
    exits.done(DaemonThread::kControl);
  });
  d.controller->wait_ready();
  return Status::Ok();
}

Status Daemon::wait() {
  Impl& d = *impl_;
  if (d.started && !d.joined) {
    ThreadExits& exits = d.shared.exits;
    exits.wait_for(DaemonThread::kControl, [&] { return d.shared.stop_requested.load(); });
    // From here on every wait is bounded (daemon.h, "Stopping").
    const int64_t deadline = monotonic_now_ns() + kStopBoundNs;
    (void)exits.join_by(d.control_thread, DaemonThread::kControl, deadline, "control");
    (void)exits.join_by(d.capture_thread, DaemonThread::kCapture, deadline, "capture");
    if (!exits.join_by(d.inference_thread, DaemonThread::kInference, deadline, "inference"))
      d.inference_abandoned = true;
    if (!exits.join_by(d.gpio_thread, DaemonThread::kGpio, deadline, "gpio"))
      d.gpio_abandoned = true;
    d.joined = true;
  }
  if (std::optional<Error> fatal = d.shared.fatal_error()) return *fatal;
  return Status::Ok();
}

void Daemon::stop() {
  impl_->shared.stop_requested = true;
  impl_->shared.wake_all();
}

Daemon::~Daemon() {
  stop();
  (void)wait();
  Impl& d = *impl_;
  d.controller->restore_signal_handlers();
  if (d.devices.gpio && !d.gpio_abandoned) {
    if (d.controller->lines().led) (void)d.devices.gpio->set(*d.controller->lines().led, false);
    d.devices.gpio->close();  // on every path
  }
  if (!d.inference_abandoned) d.shared.writer.reset();  // marks the segment closed, unlinks it
  d.shared.options.progress->detach();                  // its callbacks refer to this daemon
  if (d.shared.exits.abandoned()) keep_forever(std::move(impl_));  // a detached thread uses it
}

const std::string& Daemon::segment_name() const { return impl_->controller->segment_name(); }

DaemonStats Daemon::stats() const { return impl_->controller->snapshot(); }

Status Daemon::reload(const Config& next) { return impl_->controller->reload(next); }

}  // namespace mt::daemon
