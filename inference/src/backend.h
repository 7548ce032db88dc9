// What a loaded model file gives Model (model.h): its per-frame steps and, for TorchScript
// files, the whole-sequence methods only TorchScript has. Two implementations:
//   native_backend.cpp  device model files (native_file.h): the native steps, no libtorch
//                       (mt::runtime, what meshtalkd links)
//   torch_*.cpp         TorchScript files (mt::torchscript, torch_module.h): the lab's and the
//                       tests' binaries, which enable it (mt/inference/torchscript.h)
// No libtorch here.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/inference/mel.h"
#include "mt/inference/model.h"
#include "steps.h"

namespace mt::inference {

class ModelBackend {
 public:
  virtual ~ModelBackend() = default;
  virtual bool native_context() const = 0;
  virtual bool native_decoder() const = 0;
  virtual bool native_audio() const = 0;

  // steps.h; `model` is the Model that holds this backend (its meta and path).
  virtual Expected<std::unique_ptr<AudioStep>> new_audio_step(const Model& model) const = 0;
  virtual Expected<std::unique_ptr<ContextStep>> new_context_step(const Model& model) const = 0;
  virtual Expected<std::unique_ptr<DecoderStep>> new_decoder_step(const Model& model) const = 0;

  // The whole-sequence methods of model.h that are not loops over the steps, with their
  // inputs' sizes already checked; `mel` the utterance's log-mel (M×n_mels). The native
  // backend answers kNotSupported naming the file.
  virtual Expected<std::vector<float>> audio_codes(const Model& model, const MelFrames& mel,
                                                   int64_t frames) const = 0;
  virtual Expected<std::vector<float>> context_logits(const Model& model,
                                                      std::span<const int64_t> codes,
                                                      std::span<const float> audio) const = 0;
  virtual Expected<std::vector<int64_t>> encode(const Model& model, std::span<const float> meshes,
                                                std::span<const float> audio,
                                                std::span<const float> templ) const = 0;
  virtual Expected<std::vector<float>> audio_window_code(const Model& model,
                                                         std::span<const float> window) const = 0;
  virtual Expected<std::vector<float>> baseline_animate(const Model& model, const MelFrames& mel,
                                                        std::span<const float> templ,
                                                        int64_t frames) const = 0;
};

// What a loader gives Model::load.
struct LoadedModel {
  std::string path;  // the file loaded (the float fallback when it stood in)
  ModelMeta meta;
  std::string engine;  // "native" for device model files, "" for float files
  bool fell_back = false;
  std::unique_ptr<ModelBackend> backend;
};

using ModelLoader = Expected<LoadedModel> (*)(const std::string& path, const LoadOptions& options);

// Device model files (native_backend.cpp).
Expected<LoadedModel> load_native_model(const std::string& path, const LoadOptions& options);
// TorchScript files: set by enable_torchscript() (torch_load.cpp); null until then.
void set_torchscript_loader(ModelLoader loader);

}  // namespace mt::inference
