// meshtalk-lab: the lab's tool. The research commands (the synthetic world, models, their
// evaluation) and the device tool's (feed with the synthetic talker as a microphone, watch,
// record, bench with --model).
#include <string>
#include <vector>

#include "commands.h"
#include "lab_commands.h"
#include "mt/hostcommon/talker_source.h"
#include "mt/inference/torchscript.h"

int main(int argc, char** argv) {
  using namespace mt::cli;
  mt::hostcommon::register_talker_source();  // sim:talker:SEED, for feed
  mt::inference::enable_torchscript();       // the lab reads TorchScript files too
  std::vector<Command> commands = device_commands(cmd_bench_model);
  const std::vector<Command> lab = {
      {"dataset", "generate synthetic talking faces (speech, lips, blinks) for training",
       cmd_dataset},
      {"facekit",
       "import an ICT-FaceKit checkout; validate and describe a face-model folder; write the "
       "template a model ships with",
       cmd_facekit},
      {"render", "draw meshes into an MP4 (with audio) or a PNG (software renderer)", cmd_render},
      {"animate", "animate a face from a sound file with a model (meshes, optional video)",
       cmd_animate},
      {"retarget", "carry a mesh sequence's motion over to another face (MeshTalk re-targeting)",
       cmd_retarget},
      {"dub", "re-animate a mesh sequence's mouth for new speech, keeping its upper face", cmd_dub},
      {"eval",
       "a model's metrics on a dataset split (lip error, upper-face motion, blinks, perplexity)",
       cmd_eval},
      {"eval-real",
       "a lip check on real recordings: phones force-aligned (pocketsphinx), lips measured on "
       "them",
       cmd_eval_real},
      {"quantcheck", "how far an int8 model's meshes are from its float model's", cmd_quantcheck},
      {"model", "model files: the device model file meshtalkd runs, from a TorchScript file",
       cmd_model},
      {"blendshapes",
       "blendshape weights solved from a split's meshes (and a model's): their errors and speed",
       cmd_blendshapes},
      {"visemes", "the viseme poses measured on a split, and how often the fit names each",
       cmd_visemes},
  };
  commands.insert(commands.end(), lab.begin(), lab.end());
  const std::vector<std::string> args(argv + 1, argv + argc);
  return run_tool("meshtalk-lab", commands, args);
}
