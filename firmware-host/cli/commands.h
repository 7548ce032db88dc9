// The device tool's commands (`meshtalk`: feed, watch, record, bench shm) and the dispatcher
// both tools run (`meshtalk`, and the lab's `meshtalk-lab`, sim/lab/, which adds its research
// commands to these). Each command takes the arguments after its name and returns the process
// exit code (0 ok, 1 failure, 2 usage error); none throws.
#pragma once

#include <functional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace mt::cli {

using CommandFn = std::function<int(std::span<const std::string> args)>;

struct Command {
  std::string_view name;
  std::string_view summary;
  CommandFn run;
};

int cmd_watch(std::span<const std::string> args);
int cmd_record(std::span<const std::string> args);
int cmd_feed(std::span<const std::string> args);
// `bench shm ...`; `bench --model M ...` / `bench model ...` run `model_bench` (the lab's
// cmd_bench_model), or fail naming meshtalk-lab when it is null.
int cmd_bench(std::span<const std::string> args, const CommandFn& model_bench = {});

// feed, watch, record, bench (with `model_bench` as above).
std::vector<Command> device_commands(const CommandFn& model_bench = {});

// `tool COMMAND [options]`: help, --version, dispatch, and the usage error for an unknown
// command.
int run_tool(std::string_view tool, const std::vector<Command>& commands,
             std::span<const std::string> args);

}  // namespace mt::cli
