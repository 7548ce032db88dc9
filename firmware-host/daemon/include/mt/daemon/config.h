// meshtalkd's configuration: a TOML file (toml++) and the command line, one key table for both
// (docs/daemon.md lists every key; config_keys() is that list in code).
//
// Precedence: built-in defaults < the file given with --config < command-line flags. Every key
// of the file is also a flag: [audio] period_ms is --period-ms, a few have shorter names
// (--audio, --model, --template, --facekit, --gpio, --shm). Booleans are "--flag",
// "--flag=true|false" or "--no-flag".
//
// Errors are values and name what is wrong: the file (and line, for TOML syntax and bad
// values), the key or flag, and the value. Nothing here throws (toml++'s exceptions are caught
// in config.cpp).
//
// Threads: plain data and pure functions; any thread.
#pragma once

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <variant>
#include <vector>

#include "mt/core/error.h"

namespace mt::daemon {

enum class MuteMode {
  kClose,  // the mute switch closes the PCM (no audio reaches even the kernel's buffer)
  kStop,   // the PCM stays open but is not read (it stops at its first overrun); faster unmute
};
const char* mute_mode_name(MuteMode mode);

struct Config {
  // [audio]
  std::string audio_source;  // required: alsa:PCM | sim:FILE.wav | sim:tone:HZ ...
  int period_ms = 10;
  int periods = 4;
  std::string alsa_config;
  bool loop = false;   // sim sources: replay from the start at the end (else: stop there)
  std::string faults;  // sim sources: fault script (sim/fault_injecting_source.h)
  // [model]
  std::string model_path;  // required: a device model file
  std::string fallback;    // a device model file run when model_path cannot be loaded
  uint64_t seed = 1;
  bool argmax = false;
  std::string template_path;
  std::string expressions;  // expression shapes of the blendshape weights; "none": no weights
  // [gpio]
  std::string gpio = "none";  // gpiod:CHIP | sim | none
  int mute_line = 0;          // -1: no such line
  bool mute_active_low = false;
  int wear_line = 1;
  bool wear_active_low = false;
  int led_line = 2;
  bool led_active_low = false;
  int debounce_ms = 20;
  MuteMode mute_mode = MuteMode::kClose;
  // [shm]
  std::string shm_name = "/meshtalk";
  std::string group;
  int slots = 4;
  // [daemon]
  int max_latency_ms = 300;
  int stall_ms = 200;
  double speech_threshold_dbfs = -40.0;
  bool watchdog = true;
  int status_interval_ms = 1000;
  std::string log_level = "info";
  // [output.livelink]: Live Link Face packets of every frame's ARKit weights (docs/avatars.md)
  bool livelink_enabled = false;
  std::string livelink_address = "127.0.0.1";
  int livelink_port = 11111;
  std::string livelink_subject = "meshtalk";
  // [output.osc]: OSC messages of every frame's weights, VMC or VRChat (docs/avatars.md)
  bool osc_enabled = false;
  std::string osc_address = "127.0.0.1";
  int osc_port = 0;  // 0: the protocol's (39539 for vmc, 9000 for vrchat)
  std::string osc_protocol = "vmc";
  std::string osc_shapes = "perfect-sync";  // vmc: the avatar's clips, perfect-sync or vrm
  std::string osc_prefix = "v2/";           // vrchat: after /avatar/parameters/

  // Not a key: the file these values came from ("" when none), for messages and reloads.
  std::string config_file;

  bool operator==(const Config&) const = default;
};

// One key of the table: where it lives in TOML, its flag, and how it is checked.
struct ConfigKey {
  using Field = std::variant<std::string Config::*, int Config::*, uint64_t Config::*,
                             bool Config::*, double Config::*, MuteMode Config::*>;
  const char* section;  // "audio", or a nested table "output.livelink"
  const char* name;     // "period_ms"
  const char* flag;     // "--period-ms"
  const char* metavar;  // "MS" ("" for booleans)
  const char* help;     // one line, for --help and docs/daemon.md
  Field field;
  double min = 0, max = 0;           // numbers: the allowed range (inclusive)
  std::vector<std::string> choices;  // strings: the allowed values (empty: any)
  bool reloadable = false;           // SIGHUP applies it without a restart

  std::string dotted() const { return std::string(section) + "." + name; }  // "audio.period_ms"
};
const std::vector<ConfigKey>& config_keys();
const ConfigKey* find_key_by_flag(const std::string& flag);

// Reads the TOML file `path` over *config: keys absent from the file keep their value.
// Errors: kNotFound (no such file), kBadFormat (TOML syntax: file, line, column and why),
// kInvalidArgument (an unknown section or key, a value of the wrong type or out of range:
// file, line, key and value).
Status load_config_file(const std::string& path, Config* config);

// Sets one key from its command-line text; kInvalidArgument naming the flag and the value.
Status set_from_text(const ConfigKey& key, const std::string& text, Config* config);

// Checks what no single key can: required keys, the GPIO spec, distinct GPIO lines, the
// segment name. The first problem, naming the key (and the file, when it came from one).
Status validate(const Config& config);

// The configuration as a TOML file that load_config_file() reads back to the same Config.
std::string to_toml(const Config& config);

// Keys whose values differ between a and b ("model.path", ...).
std::vector<std::string> changed_keys(const Config& a, const Config& b);

struct CommandLine {
  std::string config_file;
  bool check_config = false;
  bool json_status = false;
  bool print_config = false;
  bool help = false;
  bool version = false;
  // Flags that set keys, in command-line order (the last one of a key wins).
  std::vector<std::pair<const ConfigKey*, std::string>> overrides;
};

// Parses meshtalkd's arguments (without argv[0]). kInvalidArgument naming the flag: unknown
// flag, missing value, a positional argument. Values are checked by resolve().
Expected<CommandLine> parse_command_line(std::span<const std::string> args);

// Defaults, then the file (if any), then the overrides; then validate(). This is also what
// SIGHUP runs again, with the same command line.
Expected<Config> resolve(const CommandLine& command_line);

// The --help text, generated from the key table.
std::string usage();

}  // namespace mt::daemon
