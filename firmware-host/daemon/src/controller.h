// The controller: the daemon's policy and its outside world. On the control thread: GPIO
// events, the privacy LED, capture on and off (Shared's requests to the capture loop), the
// inference loop's mode, signals (a self-pipe), SIGHUP reloads, systemd notifications (READY,
// STATUS, WATCHDOG, STOPPING) and --json-status; on the gpio thread: Gpio::wait_event(). It owns
// the configuration and the assets; the status it reports is one snapshot() of DaemonStatus.
#pragma once

#include <deque>
#include <string>

#include "shared.h"

namespace mt::daemon {

// The GPIO lines of a configuration, requested (the LED off).
struct GpioLines {
  std::optional<hal::LineId> mute, wear, led;
};
Expected<GpioLines> request_lines(hal::Gpio* gpio, const Config& c);

// Config::log_level as the process's log level (Daemon::create(), reload()).
void apply_log_level(const Config& c);

class Controller {
 public:
  // gpio: null without one (then `lines` is empty). model_delay_ns: the Animator's look-ahead
  // and mel window, sound → frame before any queueing (for the real-time budget).
  Controller(Shared& shared, Config config, Assets assets, hal::Gpio* gpio, GpioLines lines,
             std::string segment_name, uint32_t segment_vertices, int64_t model_delay_ns);

  // The signal handlers (DaemonOptions::handle_signals): kBusy when another Daemon of this
  // process has them. Before the threads start; restore_signal_handlers() in ~Daemon, also
  // when this controller is kept for an abandoned thread.
  Status install_signal_handlers();
  void restore_signal_handlers();
  InferenceSettings settings(const Config& c, bool fell_back) const;
  InferenceSettings initial_settings() const;

  void run();       // the control thread
  void run_gpio();  // the gpio thread (only with a Gpio)
  // Until the control thread applied the initial GPIO state, or a stop was requested.
  void wait_ready();

  Status reload(const Config& next);  // Daemon::reload(): any thread, serialised
  DaemonStats snapshot() const;       // every counter read once: stats() and the status lines
  const std::string& segment_name() const { return segment_name_; }
  const GpioLines& lines() const { return lines_; }

 private:
  void apply_policy();
  Status set_led(bool on);
  void start_capture();
  void stop_capture(bool close, int64_t ack_timeout_ns);
  void handle_signals();
  void take_gpio_events();
  void send_status(bool final);
  bool healthy();
  void reload_worker();
  void stop_sequence();

  Shared& s_;
  mutable std::mutex state_mu_;  // config_, assets_ (reload replaces them)
  Config config_;
  Assets assets_;
  hal::Gpio* gpio_;
  GpioLines lines_;
  MuteMode mute_mode_;  // not reloadable
  std::string segment_name_;
  uint32_t segment_vertices_;  // the writer's, for reload() (which never touches the writer)
  int64_t model_delay_ns_;

  std::mutex events_mu_;
  std::deque<hal::GpioEvent> events_;     // gpio thread → control, guarded by events_mu_
  UniqueFd signal_fd_, signal_write_fd_;  // the self-pipe of handle_signals

  std::mutex ready_mu_;
  std::condition_variable ready_cv_;
  bool ready_ = false;  // guarded by ready_mu_

  uint64_t last_capture_beat_ = 0, last_inference_beat_ = 0;  // control thread
  std::mutex reload_mu_;                                      // serialises reload()
  std::thread reload_thread_;  // control thread: a SIGHUP reload in progress
  std::mutex reload_state_mu_;
  bool reload_running_ = false, reload_again_ = false;  // guarded by reload_state_mu_
};

}  // namespace mt::daemon
