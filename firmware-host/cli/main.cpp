// meshtalk: the device tool (feed, watch, record, bench shm). The research commands are the
// lab's tool, meshtalk-lab (sim/lab/main.cpp).
#include <string>
#include <vector>

#include "commands.h"

int main(int argc, char** argv) {
  const std::vector<std::string> args(argv + 1, argv + argc);
  return mt::cli::run_tool("meshtalk", mt::cli::device_commands(), args);
}
