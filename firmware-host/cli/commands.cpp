// The device tool's command table and the dispatcher. Contract: commands.h.
#include "commands.h"

#include <iostream>

#include "args.h"
#include "mt/core/version.h"

namespace mt::cli {
namespace {

void print_help(std::ostream& out, std::string_view tool, const std::vector<Command>& commands) {
  out << "usage: " << tool << " COMMAND [options]   (" << tool
      << " COMMAND --help for its options)\n\n"
         "commands:\n";
  for (const auto& c : commands) out << "  " << c.name << "\n      " << c.summary << "\n";
}

}  // namespace

std::vector<Command> device_commands(const CommandFn& model_bench) {
  return {
      {"feed", "capture audio and publish one frame per 1/30 s (transport exerciser, no model)",
       cmd_feed},
      {"watch", "attach to a segment and report frame rate, age, torn reads, gaps", cmd_watch},
      {"record", "write every received frame as a mesh file (PLY or OBJ)", cmd_record},
      {"bench",
       model_bench ? "measure the transport (bench shm) or a model on one thread (bench --model M)"
                   : "measure the transport (bench shm)",
       [model_bench](std::span<const std::string> a) { return cmd_bench(a, model_bench); }},
  };
}

int run_tool(std::string_view tool, const std::vector<Command>& commands,
             std::span<const std::string> args) {
  if (args.empty()) {
    print_help(std::cerr, tool, commands);
    return kExitUsage;
  }
  if (args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
    print_help(std::cout, tool, commands);
    return 0;
  }
  if (args[0] == "--version") {
    std::cout << tool << " " << kVersion << "\n";
    return 0;
  }
  for (const auto& c : commands)
    if (args[0] == c.name) return c.run(args.subspan(1));
  std::cerr << "error: unknown command '" << args[0] << "'\n";
  print_help(std::cerr, tool, commands);
  return kExitUsage;
}

}  // namespace mt::cli
