#include "args.h"

#include <charconv>
#include <iostream>
#include <limits>
#include <sstream>

namespace mt::cli {
namespace {

template <typename T>
std::function<std::string(std::string_view)> integer_setter(T* out) {
  return [out](std::string_view text) -> std::string {
    T value{};
    const char* end = text.data() + text.size();
    auto [p, ec] = std::from_chars(text.data(), end, value);
    if (ec == std::errc::result_out_of_range)
      return "out of range (" + std::to_string(std::numeric_limits<T>::min()) + ".." +
             std::to_string(std::numeric_limits<T>::max()) + ")";
    if (ec != std::errc() || p != end || text.empty())
      return std::is_signed_v<T> ? "not an integer" : "not a non-negative integer";
    *out = value;
    return {};
  };
}

}  // namespace

Args::Args(std::string usage, std::string summary)
    : usage_(std::move(usage)), summary_(std::move(summary)) {}

Args& Args::add(Option option) {
  options_.push_back(std::move(option));
  return *this;
}

Args& Args::flag(std::string name, bool* out, std::string help) {
  return add({std::move(name), "", std::move(help), false, false, false,
              [out](std::string_view) -> std::string {
                *out = true;
                return {};
              }});
}

Args& Args::option(std::string name, std::string* out, std::string metavar, std::string help,
                   Requirement req) {
  return add({std::move(name), std::move(metavar), std::move(help), true, req == kRequired, false,
              [out](std::string_view text) -> std::string {
                if (text.empty()) return "empty";
                *out = std::string(text);
                return {};
              }});
}

Args& Args::option(std::string name, uint64_t* out, std::string metavar, std::string help,
                   Requirement req) {
  return add({std::move(name), std::move(metavar), std::move(help), true, req == kRequired, false,
              integer_setter(out)});
}

Args& Args::option(std::string name, uint32_t* out, std::string metavar, std::string help,
                   Requirement req) {
  return add({std::move(name), std::move(metavar), std::move(help), true, req == kRequired, false,
              integer_setter(out)});
}

Args& Args::option(std::string name, int* out, std::string metavar, std::string help,
                   Requirement req) {
  return add({std::move(name), std::move(metavar), std::move(help), true, req == kRequired, false,
              integer_setter(out)});
}

Args& Args::choice(std::string name, std::string* out, std::vector<std::string> choices,
                   std::string help) {
  std::string metavar;
  for (const auto& c : choices) metavar += (metavar.empty() ? "" : "|") + c;
  return add({std::move(name), metavar, std::move(help), true, false, false,
              [out, choices = std::move(choices), metavar](std::string_view text) -> std::string {
                for (const auto& c : choices) {
                  if (text == c) {
                    *out = c;
                    return {};
                  }
                }
                return "not one of " + metavar;
              }});
}

Args& Args::positional(std::string name, std::string* out, std::string help) {
  positionals_.push_back({std::move(name), "", std::move(help), true, true, false,
                          [out](std::string_view text) -> std::string {
                            *out = std::string(text);
                            return {};
                          }});
  return *this;
}

Args::Option* Args::find(std::string_view name) {
  for (auto& o : options_) {
    if (o.name == name) return &o;
  }
  return nullptr;
}

int Args::usage_error(const std::string& message) const {
  std::cerr << "error: " << message << "\nusage: " << usage_ << "\n(--help for details)\n";
  return kExitUsage;
}

std::optional<int> Args::parse(std::span<const std::string> argv) {
  std::size_t next_positional = 0;
  for (std::size_t i = 0; i < argv.size(); ++i) {
    const std::string& arg = argv[i];
    if (arg == "--help" || arg == "-h") {
      std::cout << help();
      return 0;
    }
    if (arg.size() > 1 && arg[0] == '-') {
      const auto eq = arg.find('=');
      const std::string name = arg.substr(0, eq);
      Option* o = find(name);
      if (o == nullptr) return usage_error("unknown flag " + name);
      std::string value;
      if (!o->takes_value) {
        if (eq != std::string::npos) return usage_error("flag " + name + " takes no value");
      } else if (eq != std::string::npos) {
        value = arg.substr(eq + 1);
      } else if (i + 1 < argv.size()) {
        value = argv[++i];
      } else {
        return usage_error("flag " + name + " needs a value (" + o->metavar + ")");
      }
      if (std::string why = o->set(value); !why.empty())
        return usage_error("bad value '" + value + "' for " + name + ": " + why);
      o->seen = true;
      continue;
    }
    if (next_positional >= positionals_.size())
      return usage_error("unexpected argument '" + arg + "'");
    Option& p = positionals_[next_positional++];
    if (std::string why = p.set(arg); !why.empty())
      return usage_error("bad value '" + arg + "' for " + p.name + ": " + why);
    p.seen = true;
  }
  for (const auto& p : positionals_) {
    if (!p.seen) return usage_error("missing " + p.name);
  }
  for (const auto& o : options_) {
    if (o.required && !o.seen) return usage_error("missing required " + o.name + " " + o.metavar);
  }
  return std::nullopt;
}

std::string Args::help() const {
  std::ostringstream out;
  out << "usage: " << usage_ << "\n\n" << summary_ << "\n";
  if (!positionals_.empty()) {
    out << "\narguments:\n";
    for (const auto& p : positionals_) out << "  " << p.name << "\n      " << p.help << "\n";
  }
  out << "\noptions:\n";
  for (const auto& o : options_) {
    out << "  " << o.name << (o.metavar.empty() ? "" : " " + o.metavar)
        << (o.required ? "  (required)" : "") << "\n      " << o.help << "\n";
  }
  out << "  --help\n      show this help\n";
  return out.str();
}

}  // namespace mt::cli
