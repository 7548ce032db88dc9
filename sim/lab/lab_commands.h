// The lab tool's research commands (`meshtalk-lab`, main.cpp beside this file), besides the
// device tool's (firmware-host/cli/commands.h), which it offers too. Each takes the arguments
// after its name and returns the process exit code (0 ok, 1 failure, 2 usage error).
#pragma once

#include <span>
#include <string>
#include <string_view>

#include "mt/core/error.h"

namespace mt::cli {

int cmd_render(std::span<const std::string> args);
int cmd_facekit(std::span<const std::string> args);
int cmd_dataset(std::span<const std::string> args);
int cmd_animate(std::span<const std::string> args);
int cmd_retarget(std::span<const std::string> args);
int cmd_dub(std::span<const std::string> args);
int cmd_eval(std::span<const std::string> args);
int cmd_eval_real(std::span<const std::string> args);
int cmd_quantcheck(std::span<const std::string> args);
int cmd_bench_model(std::span<const std::string> args);
int cmd_model(std::span<const std::string> args);
int cmd_blendshapes(std::span<const std::string> args);
int cmd_visemes(std::span<const std::string> args);

// "meshtalk-lab COMMAND: message" on stderr and, with --json, {"ok":false,"error","code"} on
// stdout; returns 1. For the commands with subcommands (facekit, model).
int fail_command(std::string_view command, const Error& error, bool json);

}  // namespace mt::cli
