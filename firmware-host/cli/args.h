// The command line's tiny argument parser, shared by every `meshtalk` command.
//
//   Args args("meshtalk watch --shm NAME [options]", "Attach to a segment and report ...");
//   args.option("--shm", &name, "NAME", "segment name", Args::kRequired)
//       .option("--frames", &frames, "N", "stop after N frames (0: until SIGINT)")
//       .flag("--json", &json, "print one JSON summary line on stdout");
//   if (auto exit_code = args.parse(argv)) return *exit_code;
//
// Accepts "--name VALUE" and "--name=VALUE". An unknown flag, a missing or unparsable value,
// a missing required option or a stray positional is reported on stderr, naming the flag and
// the value, and parse() returns kExitUsage; "--help" / "-h" prints the help on stdout and
// returns 0. Targets are written only when their value parsed. Not thread-safe (one per call).
#pragma once

#include <cstdint>
#include <functional>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace mt::cli {

constexpr int kExitUsage = 2;

class Args {
 public:
  enum Requirement { kOptional, kRequired };

  Args(std::string usage, std::string summary);

  Args& flag(std::string name, bool* out, std::string help);
  Args& option(std::string name, std::string* out, std::string metavar, std::string help,
               Requirement req = kOptional);
  Args& option(std::string name, uint64_t* out, std::string metavar, std::string help,
               Requirement req = kOptional);
  Args& option(std::string name, uint32_t* out, std::string metavar, std::string help,
               Requirement req = kOptional);
  Args& option(std::string name, int* out, std::string metavar, std::string help,
               Requirement req = kOptional);
  // A value that must be one of `choices`.
  Args& choice(std::string name, std::string* out, std::vector<std::string> choices,
               std::string help);
  // Positionals are taken in the order they are declared; all are required.
  Args& positional(std::string name, std::string* out, std::string help);

  // nullopt: the command goes on; otherwise the exit code to return at once.
  std::optional<int> parse(std::span<const std::string> argv);
  std::string help() const;

 private:
  struct Option {
    std::string name, metavar, help;
    bool takes_value = true;
    bool required = false;
    bool seen = false;
    // Stores the value; on failure returns why ("not a number"), empty when it parsed.
    std::function<std::string(std::string_view)> set;
  };
  Args& add(Option option);
  Option* find(std::string_view name);
  int usage_error(const std::string& message) const;

  std::string usage_, summary_;
  std::vector<Option> options_;
  std::vector<Option> positionals_;
};

}  // namespace mt::cli
