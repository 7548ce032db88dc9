// The `meshtalk` commands. Each takes the arguments after its name and returns the process
// exit code (0 ok, 1 failure, 2 usage error); none throws. Registered in main.cpp's table.
#pragma once

#include <span>
#include <string>

namespace mt::cli {

int cmd_watch(std::span<const std::string> args);
int cmd_record(std::span<const std::string> args);
int cmd_bench(std::span<const std::string> args);
int cmd_feed(std::span<const std::string> args);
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

}  // namespace mt::cli
