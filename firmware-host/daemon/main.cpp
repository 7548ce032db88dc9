// meshtalkd: the on-device daemon (docs/daemon.md). A thin command line around
// mt::daemon::Daemon: configuration, devices, signals, exit codes.
//   0  stopped cleanly (SIGTERM / SIGINT, or a finite sim source ran out)
//   1  a configuration, device, model or runtime error (the message names it)
//   2  a command-line usage error
#include <signal.h>

#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include "mt/core/log.h"
#include "mt/core/version.h"
#include "mt/daemon/config.h"
#include "mt/daemon/daemon.h"
#include "mt/hostcommon/gpio_spec.h"
#include "mt/sim/sim_gpio.h"
#include "mt/sim/sim_gpio_backdoor.h"

namespace {

int fail(const std::string& message, int code = 1) {
  std::cerr << "meshtalkd: " << message << "\n";
  return code;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace mt;
  using namespace mt::daemon;
  hostcommon::register_sim_gpio();  // --gpio sim: the simulated chip, driven by SIGUSR1/2 below
  const std::vector<std::string> args(argv + 1, argv + argc);
  auto cl = parse_command_line(args);
  if (!cl.ok()) return fail(cl.error().message(), 2);
  if (cl->help) {
    std::cout << usage();
    return 0;
  }
  if (cl->version) {
    std::cout << "meshtalkd " << kVersion << "\n";
    return 0;
  }
  auto config = resolve(*cl);
  if (!config.ok()) return fail(config.error().message());
  log::Level level = log::Level::kInfo;
  if (log::parse_level(config->log_level, &level)) log::set_level(level);
  if (cl->print_config) {
    std::cout << to_toml(*config);
    return 0;
  }
  if (cl->check_config) {
    auto summary = check_everything(*config);
    if (!summary.ok()) return fail("configuration problem: " + summary.error().message());
    std::cout << *summary << "\n";
    return 0;
  }

  auto assets = load_assets(*config);
  if (!assets.ok()) return fail(assets.error().message());
  auto devices = make_devices(*config);
  if (!devices.ok()) return fail(devices.error().message());

  // --gpio sim: a simulated chip with the headset worn and the mute switch off; SIGUSR1
  // flips the mute switch and SIGUSR2 the wear sensor (for trying the policy without a board).
  sim::SimGpioChip* sim_chip =
      config->gpio == "sim" ? static_cast<sim::SimGpioChip*>(devices->gpio.get()) : nullptr;
  std::optional<sim::SimGpioBackdoor> backdoor;
  bool sim_muted = false, sim_worn = true;
  const Config& c = *config;
  if (sim_chip != nullptr) {
    backdoor.emplace(*sim_chip);
    if (c.mute_line >= 0)
      (void)backdoor->set_input(static_cast<unsigned>(c.mute_line), c.mute_active_low);
    if (c.wear_line >= 0)
      (void)backdoor->set_input(static_cast<unsigned>(c.wear_line), !c.wear_active_low);
  }

  DaemonOptions options;
  options.handle_signals = true;
  const CommandLine command_line = *cl;
  options.reload_config = [command_line] { return resolve(command_line); };
  if (cl->json_status) options.json_status = &std::cout;
  if (sim_chip != nullptr) {
    options.on_user_signal = [&](int signo) {
      if (signo == SIGUSR1 && c.mute_line >= 0) {
        sim_muted = !sim_muted;
        (void)backdoor->set_input(static_cast<unsigned>(c.mute_line),
                                  sim_muted != c.mute_active_low);
      } else if (signo == SIGUSR2 && c.wear_line >= 0) {
        sim_worn = !sim_worn;
        (void)backdoor->set_input(static_cast<unsigned>(c.wear_line),
                                  sim_worn != c.wear_active_low);
      }
    };
  }
  auto daemon =
      Daemon::create(*config, std::move(*assets), std::move(*devices), std::move(options));
  if (!daemon.ok()) return fail(daemon.error().message());
  if (Status s = (*daemon)->start(); !s.ok()) return fail(s.error().message());
  const Status result = (*daemon)->wait();
  daemon->reset();  // LED off, segment unlinked, before the exit code
  if (!result.ok()) return fail(result.error().message());
  return 0;
}
