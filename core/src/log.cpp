#include "mt/core/log.h"

#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <mutex>

#include "mt/core/clock.h"

namespace mt::log {
namespace {

Level initial_level() {
  Level l = Level::kInfo;
  if (const char* env = std::getenv("MT_LOG_LEVEL")) parse_level(env, &l);
  return l;
}

std::atomic<Level>& current() {
  static std::atomic<Level> level{initial_level()};
  return level;
}

const char* tag(Level l) {
  switch (l) {
    case Level::kDebug: return "debug";
    case Level::kInfo: return "info";
    case Level::kWarn: return "warn";
    case Level::kError: return "error";
    case Level::kOff: return "off";
  }
  return "?";
}

}  // namespace

void set_level(Level l) { current().store(l); }
Level level() { return current().load(std::memory_order_relaxed); }

bool parse_level(const std::string& text, Level* out) {
  static const std::pair<const char*, Level> kNames[] = {{"debug", Level::kDebug},
                                                         {"info", Level::kInfo},
                                                         {"warn", Level::kWarn},
                                                         {"error", Level::kError},
                                                         {"off", Level::kOff}};
  for (const auto& [name, l] : kNames) {
    if (text == name) {
      *out = l;
      return true;
    }
  }
  return false;
}

void write(Level l, const std::string& message) {
  static std::mutex mu;
  const double t = static_cast<double>(monotonic_now_ns()) / 1e9;
  std::lock_guard lock(mu);
  std::fprintf(stderr, "[%12.6f] %-5s %s\n", t, tag(l), message.c_str());
}

}  // namespace mt::log
