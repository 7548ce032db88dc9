// Minimal thread-safe logging to stderr: one line per message, with level and monotonic time.
//   MT_LOG(kWarn) << "overrun on " << device << ", lost " << n << " frames";
#pragma once

#include <sstream>
#include <string>

namespace mt::log {

enum class Level { kDebug = 0, kInfo = 1, kWarn = 2, kError = 3, kOff = 4 };

// Messages below this level are dropped. Default kInfo; MT_LOG_LEVEL=debug|info|warn|error|off
// in the environment overrides it at start-up.
void set_level(Level level);
Level level();
bool parse_level(const std::string& text, Level* out);
void write(Level level, const std::string& message);

class Line {
 public:
  explicit Line(Level level) : level_(level) {}
  ~Line() { write(level_, stream_.str()); }
  Line(const Line&) = delete;
  Line& operator=(const Line&) = delete;
  template <typename T>
  Line& operator<<(const T& value) {
    stream_ << value;
    return *this;
  }

 private:
  Level level_;
  std::ostringstream stream_;
};

// Turns the streamed Line into void so that MT_LOG is one expression, safe in an unbraced if.
struct Voidify {
  void operator&(const Line&) {}
};

}  // namespace mt::log

// The message is not even formatted when its level is below log::level().
#define MT_LOG(lvl)                                                           \
  (::mt::log::Level::lvl < ::mt::log::level()) ? (void)0                       \
                                               : ::mt::log::Voidify() &        \
                                                     ::mt::log::Line(::mt::log::Level::lvl)
