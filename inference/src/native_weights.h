// The native steps' weights in a device model file (native_file.h; docs/runtime.md, "Device
// model files"): the int8 MeshTalk model's audio encoder, context model and decoder (with its
// template encoder), everything the device runtime runs, under the array names below.
// torch_weights.cpp takes them from a TorchScript file; `meshtalk-lab model device` writes
// them here; the device runtime reads them back without libtorch, in place.
#pragma once

#include <memory>
#include <string>
#include <string_view>

#include "context_heads.h"
#include "mt/core/error.h"
#include "mt/inference/model.h"
#include "native_audio.h"
#include "native_decoder.h"
#include "native_file.h"

namespace mt::inference {

struct NativeWeights {
  std::shared_ptr<const AudioWeights> audio;
  std::shared_ptr<const ContextWeights> context;
  std::shared_ptr<const DecoderWeights> decoder;
};

// Writes meta.json and the weights (all three, int8) to `path`, with `source_sha256` (the
// hex SHA-256 of the TorchScript file they came from) as the array "source.sha256".
Status write_native_model(const std::string& path, std::string_view meta_json,
                          const NativeWeights& w, const std::string& source_sha256);

// The weights of an opened file whose meta.json gave `meta`; they keep the file mapped.
// kCorrupt naming the file and the array for anything missing or inconsistent.
Expected<NativeWeights> read_native_model(const std::shared_ptr<const NativeFile>& file,
                                          const ModelMeta& meta);

// The SHA-256 recorded by write_native_model ("" when absent).
std::string native_model_source(const NativeFile& file);

}  // namespace mt::inference
