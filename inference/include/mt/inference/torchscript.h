// mt::torchscript: TorchScript model files (training/export.py writes them) for the lab's and the
// tests' binaries. The device runtime (mt::runtime, meshtalkd) reads device model files only
// and links no libtorch; a binary that links mt::torchscript calls enable_torchscript() once in
// its main, before loading, and Model::load then reads TorchScript files too.
#pragma once

#include <string>
#include <vector>

#include "mt/core/error.h"

namespace mt::inference {

// Lets Model::load read TorchScript files (process-wide, idempotent).
void enable_torchscript();

// Quantized engines this libtorch has, e.g. {"onednn", "qnnpack"} (Debian amd64) or
// {"onednn"} (arm64). "none" is left out.
std::vector<std::string> quantized_engines();

// The best of `available` for this CPU: onednn (several times faster than qnnpack on x86,
// the only one on Debian's arm64), then x86, fbgemm, qnnpack. "" if none.
std::string choose_engine(const std::vector<std::string>& available);

// The device model file of an int8 MeshTalk TorchScript file (docs/runtime.md, "Device model
// files"): its meta.json and the weights its native steps read, written to `out` atomically.
// kNotSupported for a float file or the regression baseline; errors name the file.
Status write_device_model(const std::string& torchscript_path, const std::string& out);

}  // namespace mt::inference
