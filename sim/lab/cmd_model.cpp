// meshtalk-lab model: model files.
//   meshtalk-lab model device MODEL.pt --out FILE.mtd [--json]
#include <sys/stat.h>

#include <cstdio>
#include <iostream>
#include <span>
#include <string>

#include "args.h"
#include "commands.h"
#include "lab_commands.h"
#include "mt/core/json.h"
#include "mt/inference/model.h"
#include "mt/inference/torchscript.h"

namespace mt::cli {
namespace {

int cmd_device(std::span<const std::string> argv) {
  std::string in, out;
  bool json = false;
  Args args("meshtalk-lab model device MODEL.pt --out FILE.mtd [--json]",
            "Write the device model file of an int8 MeshTalk TorchScript file (training/export.py\n"
            "--int8): its meta.json and the int8 weights of the native steps, which meshtalkd\n"
            "runs without libtorch (docs/runtime.md, \"Device model files\"). The file records\n"
            "the SHA-256 of MODEL.pt it came from. Written atomically.");
  args.positional("MODEL.pt", &in, "the int8 TorchScript model file")
      .option("--out", &out, "FILE", "the device model file to write (.mtd)", Args::kRequired)
      .flag("--json", &json, "print one JSON line on stdout");
  if (auto code = args.parse(argv)) return *code;
  if (in.empty()) {
    std::cerr << "meshtalk-lab model device: MODEL.pt is required\n";
    return kExitUsage;
  }
  const Status written = inference::write_device_model(in, out);
  if (!written.ok()) return fail_command("model device", written.error(), json);
  // Read back as meshtalkd will: a file that does not load is not left claimed as written.
  auto loaded = inference::Model::load(out);
  if (!loaded)
    return fail_command("model device", loaded.error().context("reading back " + out), json);
  struct stat st {};
  ::stat(out.c_str(), &st);
  const inference::ModelMeta& meta = (*loaded)->meta();
  if (json) {
    JsonObject o;
    o.add("ok", true)
        .add("in", in)
        .add("out", out)
        .add("bytes", static_cast<int64_t>(st.st_size))
        .add("vertices", meta.vertex_count)
        .add("heads", meta.heads)
        .add("classes", meta.classes);
    std::cout << o.str() << std::endl;
  } else {
    std::printf("wrote %s (%.1f MB, %u vertices, H=%d C=%d) from %s\n", out.c_str(),
                static_cast<double>(st.st_size) / 1e6, meta.vertex_count, meta.heads, meta.classes,
                in.c_str());
  }
  return 0;
}

}  // namespace

// `args` are the arguments after "model". Returns 0 ok, 1 failure, 2 usage error.
int cmd_model(std::span<const std::string> args) {
  return run_tool("meshtalk-lab model",
                  {{"device", "the device model file meshtalkd runs, from an int8 TorchScript file",
                    cmd_device}},
                  args);
}

}  // namespace mt::cli
