// meshtalk: the command-line tool. A dispatcher over the command table below; adding a
// command is one line here plus its cmd_*.cpp (declared in commands.h).
#include <iostream>
#include <string>
#include <string_view>
#include <vector>

#include "args.h"
#include "commands.h"
#include "mt/hostcommon/talker_source.h"

namespace {

struct Command {
  std::string_view name;
  std::string_view summary;
  int (*run)(std::span<const std::string> args);
};

constexpr Command kCommands[] = {
    {"feed", "capture audio and publish one frame per 1/30 s (transport exerciser, no model)", mt::cli::cmd_feed},
    {"watch", "attach to a segment and report frame rate, age, torn reads, gaps",
     mt::cli::cmd_watch},
    {"record", "write every received frame as a mesh file (PLY or OBJ)", mt::cli::cmd_record},
    {"dataset", "generate synthetic talking faces (speech, lips, blinks) for training", mt::cli::cmd_dataset},
    {"facekit", "import an ICT-FaceKit checkout; validate and describe a face-model folder", mt::cli::cmd_facekit},
    {"render", "draw meshes into an MP4 (with audio) or a PNG (software renderer)", mt::cli::cmd_render},
    {"animate", "animate a face from a sound file with a model (meshes, optional video)", mt::cli::cmd_animate},
    {"retarget", "carry a mesh sequence's motion over to another face (MeshTalk re-targeting)", mt::cli::cmd_retarget},
    {"dub", "re-animate a mesh sequence's mouth for new speech, keeping its upper face", mt::cli::cmd_dub},
    {"eval", "a model's metrics on a dataset split (lip error, upper-face motion, blinks, perplexity)", mt::cli::cmd_eval},
    {"eval-real", "a lip check on real recordings: phones force-aligned (pocketsphinx), lips measured on them", mt::cli::cmd_eval_real},
    {"quantcheck", "how far an int8 model's meshes are from its float model's", mt::cli::cmd_quantcheck},
    {"bench", "measure the transport (bench shm) or a model on one thread (bench --model M)", mt::cli::cmd_bench},
};

void print_help(std::ostream& out) {
  out << "usage: meshtalk COMMAND [options]   (meshtalk COMMAND --help for its options)\n\n"
         "commands:\n";
  for (const auto& c : kCommands) out << "  " << c.name << "\n      " << c.summary << "\n";
}

}  // namespace

int main(int argc, char** argv) {
  mt::hostcommon::register_talker_source();  // sim:talker:SEED, for feed (the lab's source)
  const std::vector<std::string> args(argv + 1, argv + argc);
  if (args.empty()) {
    print_help(std::cerr);
    return mt::cli::kExitUsage;
  }
  if (args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
    print_help(std::cout);
    return 0;
  }
  for (const auto& c : kCommands) {
    if (args[0] == c.name) return c.run(std::span(args).subspan(1));
  }
  std::cerr << "error: unknown command '" << args[0] << "'\n";
  print_help(std::cerr);
  return mt::cli::kExitUsage;
}
