#include "mt/daemon/config.h"

#include <toml++/toml.h>

#include <algorithm>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstdio>
#include <functional>
#include <sstream>

#include "meshtalk/shm_layout.h"
#include "mt/core/posix.h"

namespace mt::daemon {
namespace {

using Field = ConfigKey::Field;

ConfigKey key(const char* section, const char* name, const char* flag, const char* metavar,
              const char* help, Field field, double min = 0, double max = 0,
              std::vector<std::string> choices = {}, bool reloadable = false) {
  return ConfigKey{section,   name, flag, metavar, help, field, min, max, std::move(choices),
                   reloadable};
}

std::vector<ConfigKey> build_keys() {
  constexpr bool kReload = true;
  std::vector<ConfigKey> k;
  // [audio]
  k.push_back(key("audio", "source", "--audio", "SPEC",
                  "microphone: alsa:PCM_NAME, sim:FILE.wav, sim:tone:HZ, sim:babble:SEED, "
                  "sim:noise:SEED, sim:silence (required)",
                  &Config::audio_source));
  // At least 5 ms: the Animator interpolates capture times from its last 64 blocks, which must
  // span its look-ahead (125 ms).
  k.push_back(key("audio", "period_ms", "--period-ms", "MS", "capture period (block size), ms",
                  &Config::period_ms, 5, 1000));
  k.push_back(key("audio", "periods", "--periods", "N", "device buffer in periods",
                  &Config::periods, 2, 64));
  k.push_back(key("audio", "alsa_config", "--alsa-config", "FILE",
                  "ALSA configuration file to resolve the PCM name in (default: the system's)",
                  &Config::alsa_config));
  k.push_back(key("audio", "loop", "--loop", "",
                  "sim sources: replay from the start when they end (default: stop there)",
                  &Config::loop));
  k.push_back(key("audio", "faults", "--faults", "SCRIPT",
                  "inject faults into the source, e.g. 'overrun@2+0.1; loss@5+1' (testing)",
                  &Config::faults));
  // [model]
  k.push_back(key("model", "path", "--model", "FILE",
                  "device model file (.mtd, `meshtalk-lab model device`; required)",
                  &Config::model_path, 0, 0, {}, kReload));
  k.push_back(key("model", "fallback", "--fallback-model", "FILE",
                  "device model file to run when model.path cannot be loaded (missing, corrupt)",
                  &Config::fallback, 0, 0, {}, kReload));
  k.push_back(key("model", "seed", "--seed", "N", "sampling seed (0 .. 2^63-1)", &Config::seed, 0,
                  9.2e18, {}, kReload));
  k.push_back(key("model", "argmax", "--argmax", "",
                  "most likely code per head instead of sampling (a face without idle motion)",
                  &Config::argmax, 0, 0, {}, kReload));
  k.push_back(key("model", "template", "--template", "FILE",
                  "neutral face to animate, OBJ or PLY of the model's topology (default: "
                  "template.ply beside the model file)",
                  &Config::template_path, 0, 0, {}, kReload));
  k.push_back(key("model", "expressions", "--expressions", "FILE",
                  "expression shapes whose blendshape weights every frame carries (default: "
                  "expressions.bin beside the model file, when it is there; none: no weights)",
                  &Config::expressions, 0, 0, {}, kReload));
  // [gpio]
  k.push_back(key("gpio", "chip", "--gpio", "SPEC",
                  "gpiod:CHIP (a libgpiod chip name, path, number or label), sim, or none",
                  &Config::gpio));
  k.push_back(key("gpio", "mute_line", "--mute-line", "N", "mute switch input line (-1: none)",
                  &Config::mute_line, -1, 1023));
  k.push_back(key("gpio", "mute_active_low", "--mute-active-low", "",
                  "the mute switch reads low when muted", &Config::mute_active_low));
  k.push_back(key("gpio", "wear_line", "--wear-line", "N", "wear sensor input line (-1: none)",
                  &Config::wear_line, -1, 1023));
  k.push_back(key("gpio", "wear_active_low", "--wear-active-low", "",
                  "the wear sensor reads low when the headset is worn", &Config::wear_active_low));
  k.push_back(key("gpio", "led_line", "--led-line", "N", "privacy LED output line (-1: none)",
                  &Config::led_line, -1, 1023));
  k.push_back(key("gpio", "led_active_low", "--led-active-low", "",
                  "the LED lights when the line is driven low", &Config::led_active_low));
  k.push_back(key("gpio", "debounce_ms", "--debounce-ms", "MS", "input debounce interval, ms",
                  &Config::debounce_ms, 0, 1000));
  k.push_back(key("gpio", "mute_mode", "--mute-mode", "MODE",
                  "close: muting closes the PCM; stop: it stays open, unread", &Config::mute_mode,
                  0, 0, {"close", "stop"}));
  // [shm]
  k.push_back(key("shm", "name", "--shm", "NAME", "shared-memory segment name", &Config::shm_name));
  k.push_back(key("shm", "group", "--group", "GROUP",
                  "let this group read the segment (mode 0640; default: 0600, owner only)",
                  &Config::group));
  k.push_back(key("shm", "slots", "--slots", "N", "frame slots in the segment's ring",
                  &Config::slots, MT_SHM_MIN_SLOTS, MT_SHM_MAX_SLOTS));
  // [daemon]
  k.push_back(key("daemon", "max_latency_ms", "--max-latency-ms", "MS",
                  "audio that would be published later than this after its sound is dropped",
                  &Config::max_latency_ms, 50, 10000, {}, kReload));
  k.push_back(key("daemon", "stall_ms", "--stall-ms", "MS",
                  "no audio for this long from a running microphone: keep the face alive on "
                  "silence, flagged degraded",
                  &Config::stall_ms, 20, 10000, {}, kReload));
  k.push_back(key("daemon", "speech_threshold_dbfs", "--speech-threshold-dbfs", "DB",
                  "a frame whose audio RMS is above this is flagged speech, else silence",
                  &Config::speech_threshold_dbfs, -120, 0, {}, kReload));
  k.push_back(key("daemon", "watchdog", "--watchdog", "",
                  "send systemd WATCHDOG=1 while healthy, when the unit sets WatchdogSec",
                  &Config::watchdog));
  k.push_back(key("daemon", "status_interval_ms", "--status-interval-ms", "MS",
                  "how often statistics and STATUS= are updated, ms", &Config::status_interval_ms,
                  100, 60000, {}, kReload));
  k.push_back(key("daemon", "log_level", "--log-level", "LEVEL", "debug, info, warn or error",
                  &Config::log_level, 0, 0, {"debug", "info", "warn", "error"}, kReload));
  // [output.livelink]
  k.push_back(key("output.livelink", "enabled", "--livelink", "",
                  "send every frame's ARKit weights as Live Link Face packets over UDP (Unreal "
                  "Engine's Live Link: MetaHuman; docs/avatars.md)",
                  &Config::livelink_enabled, 0, 0, {}, kReload));
  k.push_back(key("output.livelink", "address", "--livelink-address", "HOST",
                  "the Live Link receiver's address (a host name is resolved at start and reload)",
                  &Config::livelink_address, 0, 0, {}, kReload));
  k.push_back(key("output.livelink", "port", "--livelink-port", "PORT",
                  "the Live Link receiver's UDP port", &Config::livelink_port, 1, 65535, {},
                  kReload));
  k.push_back(key("output.livelink", "subject", "--livelink-subject", "NAME",
                  "the Live Link subject name Unreal lists", &Config::livelink_subject, 0, 0, {},
                  kReload));
  // [output.osc]
  k.push_back(key("output.osc", "enabled", "--osc", "",
                  "send every frame's weights as OSC messages over UDP (VMC: VSeeFace, Warudo, "
                  "VRM apps; or VRChat's avatar parameters; docs/avatars.md)",
                  &Config::osc_enabled, 0, 0, {}, kReload));
  k.push_back(key("output.osc", "address", "--osc-address", "HOST",
                  "the OSC receiver's address (a host name is resolved at start and reload)",
                  &Config::osc_address, 0, 0, {}, kReload));
  k.push_back(key("output.osc", "port", "--osc-port", "PORT",
                  "the OSC receiver's UDP port; 0: the protocol's (39539 for vmc, 9000 for "
                  "vrchat)",
                  &Config::osc_port, 0, 65535, {}, kReload));
  k.push_back(key("output.osc", "protocol", "--osc-protocol", "NAME",
                  "vmc (/VMC/Ext/Blend/Val and Apply) or vrchat (Unified Expressions avatar "
                  "parameters)",
                  &Config::osc_protocol, 0, 0, {"vmc", "vrchat"}, kReload));
  k.push_back(key("output.osc", "shapes", "--osc-shapes", "SET",
                  "vmc: the avatar's blend shape clips, perfect-sync (ARKit's 52) or vrm (the "
                  "presets A I U E O Blink_L Blink_R)",
                  &Config::osc_shapes, 0, 0, {"perfect-sync", "vrm"}, kReload));
  k.push_back(key("output.osc", "prefix", "--osc-prefix", "TEXT",
                  "vrchat: what follows /avatar/parameters/ before each parameter's name",
                  &Config::osc_prefix, 0, 0, {}, kReload));
  return k;
}

std::string format_number(double v) {
  if (v == std::floor(v) && std::abs(v) < 1e18) return std::to_string(static_cast<long long>(v));
  std::ostringstream o;
  o << v;
  return o.str();
}

std::string join(const std::vector<std::string>& v, const char* sep) {
  std::string out;
  for (const auto& s : v) out += (out.empty() ? "" : sep) + s;
  return out;
}

// Value checks shared by the file and the command line. `where` names the origin:
// "--period-ms" or "meshtalkd.toml:3: audio.period_ms".
Status check_range(const ConfigKey& k, double v, const std::string& where,
                   const std::string& text) {
  // First: NaN fails every comparison, so the range test below would let it through.
  if (!std::isfinite(v))
    return Error(Errc::kInvalidArgument, where + ": " + text + " is not finite (" +
                                             format_number(k.min) + ".." + format_number(k.max) +
                                             ")");
  if (v < k.min || v > k.max)
    return Error(Errc::kInvalidArgument, where + ": " + text + " is out of range (" +
                                             format_number(k.min) + ".." + format_number(k.max) +
                                             ")");
  return Status::Ok();
}

Status set_string(const ConfigKey& k, const std::string& value, const std::string& where,
                  Config* c) {
  if (!k.choices.empty() && std::find(k.choices.begin(), k.choices.end(), value) == k.choices.end())
    return Error(Errc::kInvalidArgument,
                 where + ": '" + value + "' is not one of " + join(k.choices, ", "));
  return std::visit(
      [&](auto member) -> Status {
        using M = decltype(member);
        if constexpr (std::is_same_v<M, std::string Config::*>) {
          c->*member = value;
        } else if constexpr (std::is_same_v<M, MuteMode Config::*>) {
          c->*member = value == "stop" ? MuteMode::kStop : MuteMode::kClose;
        } else {
          return Error(Errc::kInternal, where + ": not a string key");
        }
        return Status::Ok();
      },
      k.field);
}

Status set_number(const ConfigKey& k, double v, const std::string& where, const std::string& text,
                  Config* c) {
  MT_RETURN_IF_ERROR(check_range(k, v, where, text));
  return std::visit(
      [&](auto member) -> Status {
        using M = decltype(member);
        if constexpr (std::is_same_v<M, int Config::*>) {
          if (v != std::floor(v))
            return Error(Errc::kInvalidArgument, where + ": " + text + " is not a whole number");
          c->*member = static_cast<int>(v);
        } else if constexpr (std::is_same_v<M, uint64_t Config::*>) {
          if (v != std::floor(v))
            return Error(Errc::kInvalidArgument, where + ": " + text + " is not a whole number");
          c->*member = static_cast<uint64_t>(v);
        } else if constexpr (std::is_same_v<M, double Config::*>) {
          c->*member = v;
        } else {
          return Error(Errc::kInternal, where + ": not a number key");
        }
        return Status::Ok();
      },
      k.field);
}

bool is_string_key(const ConfigKey& k) {
  return std::holds_alternative<std::string Config::*>(k.field) ||
         std::holds_alternative<MuteMode Config::*>(k.field);
}
bool is_bool_key(const ConfigKey& k) { return std::holds_alternative<bool Config::*>(k.field); }

std::string type_name(const ConfigKey& k) {
  if (is_string_key(k)) return "a string";
  if (is_bool_key(k)) return "true or false";
  if (std::holds_alternative<double Config::*>(k.field)) return "a number";
  return "an integer";
}

std::string value_text(const ConfigKey& k, const Config& c) {
  return std::visit(
      [&](auto member) -> std::string {
        using M = decltype(member);
        if constexpr (std::is_same_v<M, std::string Config::*>) {
          return c.*member;
        } else if constexpr (std::is_same_v<M, MuteMode Config::*>) {
          return mute_mode_name(c.*member);
        } else if constexpr (std::is_same_v<M, bool Config::*>) {
          return c.*member ? "true" : "false";
        } else if constexpr (std::is_same_v<M, double Config::*>) {
          return format_number(c.*member);
        } else {
          return std::to_string(c.*member);
        }
      },
      k.field);
}

// A TOML value for to_toml(): strings quoted and escaped, control characters (which TOML
// forbids raw in a basic string; a path may hold any but NUL) as \uXXXX.
std::string toml_value(const ConfigKey& k, const Config& c) {
  const std::string v = value_text(k, c);
  if (!is_string_key(k)) return v;
  std::string q = "\"";
  for (char ch : v) {
    const auto u = static_cast<unsigned char>(ch);
    if (ch == '"' || ch == '\\') {
      q += '\\';
      q += ch;
    } else if (u < 0x20 || u == 0x7f) {
      char esc[8];
      std::snprintf(esc, sizeof esc, "\\u%04X", u);
      q += esc;
    } else {
      q += ch;
    }
  }
  return q + "\"";
}

// Keys and flags that existed once, and what replaced them (appended to "unknown ...").
std::string removed_key_note(const std::string& key_or_flag) {
  if (key_or_flag == "model.facekit" || key_or_flag == "--facekit")
    return " (removed: the default template is template.ply beside the model, written by "
           "`meshtalk-lab facekit template`; give another with model.template / --template)";
  if (key_or_flag == "model.threads" || key_or_flag == "--threads" ||
      key_or_flag == "model.engine" || key_or_flag == "--engine")
    return " (removed: meshtalkd runs device model files on its native int8 kernels, on the "
           "inference thread, without libtorch's threads or quantized engines)";
  if (key_or_flag == "model.int8_fallback" || key_or_flag == "--int8-fallback")
    return " (removed: use model.fallback / --fallback-model, a device model file)";
  return "";
}

std::string where_in_file(const std::string& path, const toml::source_region& src,
                          const std::string& dotted) {
  return path + ":" + std::to_string(src.begin.line) + ": " + dotted;
}

Status set_from_node(const ConfigKey& k, const toml::node& node, const std::string& path,
                     Config* c) {
  const std::string where = where_in_file(path, node.source(), k.dotted());
  if (is_string_key(k)) {
    if (!node.is_string())
      return Error(Errc::kInvalidArgument, where + ": expected " + type_name(k));
    return set_string(k, node.as_string()->get(), where, c);
  }
  if (is_bool_key(k)) {
    if (!node.is_boolean())
      return Error(Errc::kInvalidArgument, where + ": expected " + type_name(k));
    c->*std::get<bool Config::*>(k.field) = node.as_boolean()->get();
    return Status::Ok();
  }
  const bool real = std::holds_alternative<double Config::*>(k.field);
  if (node.is_integer() && std::holds_alternative<uint64_t Config::*>(k.field)) {
    const int64_t v = node.as_integer()->get();  // TOML integers are int64: no double detour
    if (v < 0)
      return Error(Errc::kInvalidArgument, where + ": " + std::to_string(v) +
                                               " is out of range (0.." + std::to_string(INT64_MAX) +
                                               ")");
    c->*std::get<uint64_t Config::*>(k.field) = static_cast<uint64_t>(v);
    return Status::Ok();
  }
  if (node.is_integer()) {
    const int64_t v = node.as_integer()->get();
    return set_number(k, static_cast<double>(v), where, std::to_string(v), c);
  }
  if (real && node.is_floating_point()) {
    const double v = node.as_floating_point()->get();
    return set_number(k, v, where, format_number(v), c);
  }
  return Error(Errc::kInvalidArgument, where + ": expected " + type_name(k));
}

}  // namespace

const char* mute_mode_name(MuteMode mode) { return mode == MuteMode::kStop ? "stop" : "close"; }

const std::vector<ConfigKey>& config_keys() {
  static const std::vector<ConfigKey> keys = build_keys();
  return keys;
}

const ConfigKey* find_key_by_flag(const std::string& flag) {
  for (const auto& k : config_keys())
    if (flag == k.flag) return &k;
  return nullptr;
}

Status set_from_text(const ConfigKey& k, const std::string& text, Config* c) {
  const std::string where = std::string(k.flag);
  if (is_string_key(k)) return set_string(k, text, where, c);
  if (is_bool_key(k)) {
    if (text != "true" && text != "false")
      return Error(Errc::kInvalidArgument, where + ": '" + text + "' is not true or false");
    c->*std::get<bool Config::*>(k.field) = text == "true";
    return Status::Ok();
  }
  double v = 0;
  const char* end = text.data() + text.size();
  if (std::holds_alternative<double Config::*>(k.field)) {
    char* e = nullptr;
    v = std::strtod(text.c_str(), &e);
    if (text.empty() || e != end)
      return Error(Errc::kInvalidArgument, where + ": '" + text + "' is not a number");
    // nan, inf and overflowing values (1e999) go on to check_range, which refuses them.
  } else if (std::holds_alternative<uint64_t Config::*>(k.field)) {
    uint64_t u = 0;
    const auto r = std::from_chars(text.data(), end, u);
    if (text.empty() || r.ec != std::errc() || r.ptr != end)
      return Error(Errc::kInvalidArgument, where + ": '" + text + "' is not a whole number");
    if (u > static_cast<uint64_t>(INT64_MAX))  // what a TOML file can hold
      return Error(Errc::kInvalidArgument,
                   where + ": " + text + " is out of range (0.." + std::to_string(INT64_MAX) + ")");
    c->*std::get<uint64_t Config::*>(k.field) = u;  // no double detour: exact
    return Status::Ok();
  } else {
    long long i = 0;
    const auto r = std::from_chars(text.data(), end, i);
    if (text.empty() || r.ec != std::errc() || r.ptr != end)
      return Error(Errc::kInvalidArgument, where + ": '" + text + "' is not a whole number");
    v = static_cast<double>(i);
  }
  return set_number(k, v, where, text, c);
}

Status load_config_file(const std::string& path, Config* config) {
  MT_RETURN_IF_ERROR(check_regular_file(path, "configuration file"));
  toml::table table;
  try {
    table = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    return Error(Errc::kBadFormat, path + ":" + std::to_string(e.source().begin.line) + ":" +
                                       std::to_string(e.source().begin.column) + ": " +
                                       std::string(e.description()));
  } catch (const std::exception& e) {
    return Error(Errc::kIo, "reading configuration file " + path + ": " + e.what());
  }
  Config c = *config;
  // A section holds keys ([audio]) or, as [output], the tables of nested sections
  // ([output.livelink]).
  auto is_section = [](const std::string& name) {
    return std::any_of(config_keys().begin(), config_keys().end(),
                       [&](const ConfigKey& k) { return name == k.section; });
  };
  auto is_parent = [](const std::string& name) {
    return std::any_of(config_keys().begin(), config_keys().end(), [&](const ConfigKey& k) {
      return std::string(k.section).rfind(name + ".", 0) == 0;
    });
  };
  std::string sections;
  for (const auto& k : config_keys())
    if (sections.find(std::string(k.section) + ",") == std::string::npos)
      sections += std::string(k.section) + ", ";
  sections = sections.substr(0, sections.size() - 2);
  std::function<Status(const std::string&, const toml::node&)> read_section =
      [&](const std::string& sname, const toml::node& section) -> Status {
    const toml::table* t = section.as_table();
    const bool known = is_section(sname), parent = is_parent(sname);
    if ((!known && !parent) || t == nullptr)
      return Error(Errc::kInvalidArgument,
                   where_in_file(path, section.source(), sname) +
                       (known || parent ? ": expected a table [" + sname + "]"
                                        : ": unknown section (expected " + sections + ")"));
    for (const auto& [key_name, node] : *t) {
      const std::string kname(key_name.str());
      if (!known) {  // [output]: only nested sections
        MT_RETURN_IF_ERROR(read_section(sname + "." + kname, node));
        continue;
      }
      const ConfigKey* found = nullptr;
      for (const auto& k : config_keys())
        if (sname == k.section && kname == k.name) found = &k;
      if (found == nullptr)
        return Error(Errc::kInvalidArgument,
                     where_in_file(path, node.source(), sname + "." + kname) + ": unknown key" +
                         removed_key_note(sname + "." + kname));
      MT_RETURN_IF_ERROR(set_from_node(*found, node, path, &c));
    }
    return Status::Ok();
  };
  for (const auto& [section_name, section] : table)
    MT_RETURN_IF_ERROR(read_section(std::string(section_name.str()), section));
  c.config_file = path;
  *config = std::move(c);
  return Status::Ok();
}

Status validate(const Config& c) {
  const std::string origin = c.config_file.empty() ? "" : " (configuration " + c.config_file + ")";
  if (c.audio_source.empty())
    return Error(Errc::kInvalidArgument, "no audio source: set audio.source or --audio" + origin);
  if (c.model_path.empty())
    return Error(Errc::kInvalidArgument, "no model: set model.path or --model" + origin);
  if (c.gpio != "none" && c.gpio != "sim" && !(c.gpio.rfind("gpiod:", 0) == 0 && c.gpio.size() > 6))
    return Error(Errc::kInvalidArgument,
                 "gpio.chip / --gpio: '" + c.gpio + "' is not gpiod:CHIP, sim or none" + origin);
  if (c.gpio != "none") {
    const std::pair<const char*, int> lines[] = {{"gpio.mute_line", c.mute_line},
                                                 {"gpio.wear_line", c.wear_line},
                                                 {"gpio.led_line", c.led_line}};
    for (std::size_t i = 0; i < 3; ++i)
      for (std::size_t j = i + 1; j < 3; ++j)
        if (lines[i].second >= 0 && lines[i].second == lines[j].second)
          return Error(Errc::kInvalidArgument, std::string(lines[i].first) + " and " +
                                                   lines[j].first + " are both line " +
                                                   std::to_string(lines[i].second) + origin);
  }
  if (const char* why = mt_shm_name_problem(c.shm_name.c_str()))
    return Error(Errc::kInvalidArgument, "shm.name / --shm: '" + c.shm_name + "': " + why + origin);
  if (!c.faults.empty() && c.audio_source.rfind("sim:", 0) != 0)
    return Error(Errc::kInvalidArgument,
                 "audio.faults / --faults: fault injection needs a sim: "
                 "source, not '" +
                     c.audio_source + "'" + origin);
  if (c.livelink_enabled &&
      (c.livelink_address.empty() || c.livelink_subject.empty() || c.livelink_subject.size() > 255))
    return Error(Errc::kInvalidArgument,
                 "output.livelink: an address and a subject of 1 to 255 bytes are needed" + origin);
  if (c.osc_enabled && c.osc_address.empty())
    return Error(Errc::kInvalidArgument, "output.osc: an address is needed" + origin);
  return Status::Ok();
}

std::string to_toml(const Config& c) {
  std::string out = "# meshtalkd configuration (docs/daemon.md)\n";
  std::string section;
  for (const auto& k : config_keys()) {
    if (section != k.section) {
      section = k.section;
      out += "\n[" + section + "]\n";
    }
    out += std::string(k.name) + " = " + toml_value(k, c) + "\n";
  }
  return out;
}

std::vector<std::string> changed_keys(const Config& a, const Config& b) {
  std::vector<std::string> out;
  for (const auto& k : config_keys())
    if (value_text(k, a) != value_text(k, b)) out.push_back(k.dotted());
  return out;
}

Expected<CommandLine> parse_command_line(std::span<const std::string> args) {
  CommandLine cl;
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    std::string name = a, value;
    bool has_value = false;
    if (const auto eq = a.find('='); a.rfind("--", 0) == 0 && eq != std::string::npos) {
      name = a.substr(0, eq);
      value = a.substr(eq + 1);
      has_value = true;
    }
    auto take_value = [&]() -> Expected<std::string> {
      if (has_value) return value;
      if (i + 1 >= args.size()) return Error(Errc::kInvalidArgument, name + " needs a value");
      return args[++i];
    };
    auto plain_flag = [&](bool* out) -> Status {
      if (has_value) return Error(Errc::kInvalidArgument, name + " takes no value");
      *out = true;
      return Status::Ok();
    };
    if (name == "--config") {
      auto v = take_value();
      if (!v) return v.error();
      cl.config_file = *v;
    } else if (name == "--check-config") {
      MT_RETURN_IF_ERROR(plain_flag(&cl.check_config));
    } else if (name == "--json-status") {
      MT_RETURN_IF_ERROR(plain_flag(&cl.json_status));
    } else if (name == "--print-config") {
      MT_RETURN_IF_ERROR(plain_flag(&cl.print_config));
    } else if (name == "--help" || name == "-h") {
      cl.help = true;
    } else if (name == "--version") {
      cl.version = true;
    } else if (const ConfigKey* k = find_key_by_flag(name)) {
      if (is_bool_key(*k)) {
        cl.overrides.emplace_back(k, has_value ? value : "true");
      } else {
        auto v = take_value();
        if (!v) return v.error();
        cl.overrides.emplace_back(k, *v);
      }
    } else if (name.rfind("--no-", 0) == 0 && find_key_by_flag("--" + name.substr(5)) != nullptr &&
               is_bool_key(*find_key_by_flag("--" + name.substr(5)))) {
      if (has_value) return Error(Errc::kInvalidArgument, name + " takes no value");
      cl.overrides.emplace_back(find_key_by_flag("--" + name.substr(5)), "false");
    } else if (a.rfind("-", 0) == 0) {
      const std::string note = removed_key_note(name);
      return Error(Errc::kInvalidArgument,
                   "unknown flag " + name + (note.empty() ? " (see meshtalkd --help)" : note));
    } else {
      return Error(Errc::kInvalidArgument,
                   "unexpected argument '" + a + "' (see meshtalkd --help)");
    }
  }
  return cl;
}

Expected<Config> resolve(const CommandLine& cl) {
  Config c;
  if (!cl.config_file.empty()) MT_RETURN_IF_ERROR(load_config_file(cl.config_file, &c));
  for (const auto& [k, text] : cl.overrides) MT_RETURN_IF_ERROR(set_from_text(*k, text, &c));
  MT_RETURN_IF_ERROR(validate(c));
  return c;
}

std::string usage() {
  std::string out =
      "usage: meshtalkd [--config FILE] --model FILE --audio SPEC [--gpio gpiod:CHIP|sim|none]\n"
      "                 [--shm NAME] [--template FACE.obj] [options]\n"
      "\n"
      "The on-device daemon: microphone -> MeshTalk model -> face meshes in shared memory,\n"
      "30 frames a second, with the privacy GPIO policy (mute switch, wear sensor, LED).\n"
      "Every configuration key is also a flag; flags override the file. docs/daemon.md is\n"
      "the manual. Signals: SIGHUP reloads the configuration, template and model; SIGTERM and\n"
      "SIGINT stop cleanly.\n"
      "\n"
      "  --config FILE        TOML configuration file\n"
      "  --check-config       validate everything (files, model, template, devices), exit 0/1\n"
      "  --print-config       print the effective configuration as TOML and exit\n"
      "  --json-status        print one JSON status line on stdout per status interval\n"
      "  --help, --version\n";
  std::string section;
  for (const auto& k : config_keys()) {
    if (section != k.section) {
      section = k.section;
      out += "\n[" + section + "]\n";
    }
    std::string left =
        "  " + std::string(k.flag) + (k.metavar[0] ? " " + std::string(k.metavar) : "");
    if (left.size() < 26) left.resize(26, ' ');
    out += left + " " + k.help;
    Config defaults;
    const std::string d = value_text(k, defaults);
    if (!d.empty() && !is_bool_key(k)) out += " [" + d + "]";
    out += "\n";
  }
  return out;
}

}  // namespace mt::daemon
