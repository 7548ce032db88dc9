// The libtorch side of mt::runtime, shared by torch_model.cpp and animator.cpp (the only
// files that include libtorch; each one compiles slowly).
#pragma once

#include <torch/script.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "context_heads.h"
#include "native_audio.h"
#include "native_decoder.h"
#include "mt/inference/model.h"

namespace mt::inference {

struct Model::Impl {
  torch::jit::Module module;
  std::string path;
  // Methods looked up once at load (each lookup is a hash map search).
  std::optional<torch::jit::Method> audio_initial_state, audio_push, context_initial_state,
      context_step, encode_template, decoder_initial_state, decode_step, audio_codes, sample,
      context_logits, encode, decode, animate, audio_window_code, context_bases;
  // The native head loop of context_step (context_heads.h), when the file exports
  // context_bases and the pack_step() weights and LoadOptions::native_context is on; the
  // tensors its weights point into.
  std::shared_ptr<const ContextWeights> native_context;
  std::vector<torch::Tensor> native_tensors;
  // The native decoder step (native_decoder.h), int8 MeshTalk files with
  // LoadOptions::native_decoder on; decode_step, decode and animate are then unset.
  std::shared_ptr<const DecoderWeights> native_decoder;
  // The native audio step (native_audio.h), files with a quantized audio encoder and
  // LoadOptions::native_audio on: the Animator's audio_push (the whole-sequence audio_codes
  // stays TorchScript's).
  std::shared_ptr<const AudioWeights> native_audio;

  // Calls `method` (named `name`) with `args` in inference mode; libtorch's exceptions become
  // kInternal errors naming the file and the method.
  Expected<c10::IValue> call(const std::optional<torch::jit::Method>& method, const char* name,
                             std::vector<c10::IValue> args) const;
};

// One native context step (impl.native_context): the codes-independent part (natively, or
// TorchScript's context_bases), the head loop, and `history` (the context state: float,
// contiguous, owned by the caller) shifted in place to hold this frame. Writes codes [H].
struct NativeContextScratch {
  explicit NativeContextScratch(const ContextWeights& w);
  std::vector<float> bases, oa, logits, now;
};
Status native_context_step(const Model::Impl& impl, ContextHeads& heads,
                           NativeContextScratch& scratch, const torch::Tensor& audio_code,
                           torch::Tensor& history, std::span<const float> gumbel,
                           std::span<int64_t> codes);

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
