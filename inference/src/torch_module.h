// mt::torchscript, the TorchScript files' backend (backend.h): the loaded module (TorchModule)
// and what the files that include libtorch share. Those files, one job each (each compiles
// slowly):
//   torch_load.cpp      the archive: meta.json, the quantized engine, the module and its methods
//   torch_weights.cpp   the int8 weights the native steps read, taken from the module
//   torch_steps.cpp     the per-frame steps (steps.h), TorchScript or native, chosen here
//   torch_sequence.cpp  the whole-sequence methods only TorchScript has (audio_codes, encode, ...)
//   torch_device.cpp    a device model file from a TorchScript file
#pragma once

#include <torch/script.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "backend.h"
#include "context_heads.h"
#include "mt/inference/model.h"
#include "native_audio.h"
#include "native_decoder.h"

namespace mt::inference {

// What Model holds of a TorchScript file (its backend.h backend): the module, its methods and
// the native steps' weights.
struct TorchModule final : ModelBackend {
  torch::jit::Module module;
  std::string path;
  // Methods looked up once at load (each lookup is a hash map search).
  struct Methods {
    std::optional<torch::jit::Method> audio_initial_state, audio_push, context_initial_state,
        context_step, encode_template, decoder_initial_state, decode_step, audio_codes,
        context_logits, encode, animate, audio_window_code, context_bases;
  } m;
  // The weights of the native steps, each set when load() chose that step's native
  // implementation (LoadOptions::native_*); null: TorchScript's method runs it.
  // The context step (context_heads.h): files that export context_bases and the pack_step()
  // weights; native_tensors keeps alive the tensors its float weights point into.
  std::shared_ptr<const ContextWeights> context_weights;
  std::vector<torch::Tensor> native_tensors;
  // The decoder step (native_decoder.h), int8 MeshTalk files. The module's own last decoder
  // layer is a placeholder from then on, so decode_step is unset.
  std::shared_ptr<const DecoderWeights> decoder_weights;
  // The audio step (native_audio.h), files whose audio encoder is int8.
  std::shared_ptr<const AudioWeights> audio_weights;

  // Calls `method` (named `name`) with `args` in inference mode; libtorch's exceptions become
  // kInternal errors naming the file and the method.
  Expected<c10::IValue> call(const std::optional<torch::jit::Method>& method, const char* name,
                             std::vector<c10::IValue> args) const;
  // The same for a method that returns one tensor.
  Expected<torch::Tensor> call_tensor(const std::optional<torch::jit::Method>& method,
                                      const char* name, std::vector<c10::IValue> args) const;

  // backend.h (torch_steps.cpp, torch_sequence.cpp).
  bool native_context() const override { return context_weights != nullptr; }
  bool native_decoder() const override { return decoder_weights != nullptr; }
  bool native_audio() const override { return audio_weights != nullptr; }
  Expected<std::unique_ptr<AudioStep>> new_audio_step(const Model& model) const override;
  Expected<std::unique_ptr<ContextStep>> new_context_step(const Model& model) const override;
  Expected<std::unique_ptr<DecoderStep>> new_decoder_step(const Model& model) const override;
  Expected<std::vector<float>> audio_codes(const Model& model, const MelFrames& mel,
                                           int64_t frames) const override;
  Expected<std::vector<float>> context_logits(const Model& model, std::span<const int64_t> codes,
                                              std::span<const float> audio) const override;
  Expected<std::vector<int64_t>> encode(const Model& model, std::span<const float> meshes,
                                        std::span<const float> audio,
                                        std::span<const float> templ) const override;
  Expected<std::vector<float>> audio_window_code(const Model& model,
                                                 std::span<const float> window) const override;
  Expected<std::vector<float>> baseline_animate(const Model& model, const MelFrames& mel,
                                                std::span<const float> templ,
                                                int64_t frames) const override;
};

// A TorchScript file as backend.h's loader does (torch_load.cpp); backend is a TorchModule.
Expected<LoadedModel> load_torchscript(const std::string& path, const LoadOptions& options);

// The native steps' weights from the module (torch_weights.cpp); errors are kCorrupt naming
// the file. take_context_weights gives null for a float file exported without pack_step(),
// take_audio_weights for a float audio encoder: TorchScript runs those steps.
// take_decoder_weights replaces the module's copy of the last decoder layer by a
// placeholder (20 MB at 6,706 vertices): TorchScript's decoder paths are unusable after it.
Expected<std::shared_ptr<const ContextWeights>> take_context_weights(TorchModule& impl,
                                                                     const ModelMeta& meta);
Expected<std::shared_ptr<const DecoderWeights>> take_decoder_weights(TorchModule& impl,
                                                                     const ModelMeta& meta);
Expected<std::shared_ptr<const AudioWeights>> take_audio_weights(TorchModule& impl,
                                                                 const ModelMeta& meta);

// A message from a libtorch exception without its C++ backtrace, first line only.
std::string torch_message(const std::exception& e);

// Non-owning float tensor over data (the callee must not keep it).
inline torch::Tensor float_view(std::span<const float> data, c10::IntArrayRef shape) {
  return torch::from_blob(const_cast<float*>(data.data()), shape, torch::kFloat32);
}
inline torch::Tensor long_view(std::span<const int64_t> data, c10::IntArrayRef shape) {
  return torch::from_blob(const_cast<int64_t*>(data.data()), shape, torch::kInt64);
}

// Copies a tensor's values (any shape) into a vector, converting to T.
template <typename T>
std::vector<T> to_vector(const torch::Tensor& t) {
  torch::Tensor c = t.contiguous();
  if constexpr (std::is_same_v<T, float>) {
    c = c.to(torch::kFloat32);
  } else {
    c = c.to(torch::kInt64);
  }
  const T* p = c.data_ptr<T>();
  return std::vector<T>(p, p + c.numel());
}

}  // namespace mt::inference
