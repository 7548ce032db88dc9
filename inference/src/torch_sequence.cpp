// The whole-sequence methods only TorchScript has (backend.h): audio codes, logits, the
// expression encoder and the baseline's animate, from the file's sequence methods, their
// inputs' sizes checked by Model (model.cpp). See torch_module.h.
#include "torch_module.h"

namespace mt::inference {
namespace {

// The utterance's log-mel as an M×n_mels tensor over mel's values (which must outlive its use).
torch::Tensor mel_view(const MelFrames& mel, int64_t n_mels) {
  const int64_t m = mel.n_frames();
  return m > 0 ? float_view(mel.data, {m, n_mels}) : torch::zeros({0, n_mels});
}

}  // namespace

Expected<std::vector<float>> TorchModule::audio_codes(const Model& model, const MelFrames& mel,
                                                      int64_t frames) const {
  auto r = call(m.audio_codes, "audio_codes", {mel_view(mel, model.meta().mel.n_mels), frames});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

Expected<std::vector<float>> TorchModule::context_logits(const Model& model,
                                                         std::span<const int64_t> codes,
                                                         std::span<const float> audio) const {
  const int64_t a = model.meta().code_size, h = model.meta().heads;
  const int64_t t = static_cast<int64_t>(codes.size()) / h;
  auto r = call(m.context_logits, "context_logits",
                {long_view(codes, {t, h}), float_view(audio, {t, a})});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

Expected<std::vector<int64_t>> TorchModule::encode(const Model& model,
                                                   std::span<const float> meshes,
                                                   std::span<const float> audio,
                                                   std::span<const float> templ) const {
  const int64_t v = model.meta().vertex_count, a = model.meta().code_size;
  const int64_t t = static_cast<int64_t>(meshes.size()) / (v * 3);
  auto r =
      call(m.encode, "encode",
           {float_view(meshes, {t, v, 3}), float_view(audio, {t, a}), float_view(templ, {v, 3})});
  if (!r) return r.error();
  return to_vector<int64_t>(r->toTensor());
}

Expected<std::vector<float>> TorchModule::audio_window_code(const Model& model,
                                                            std::span<const float> window) const {
  const int64_t w = model.meta().window_frames, n = model.meta().mel.n_mels;
  auto r = call(m.audio_window_code, "audio_window_code", {float_view(window, {w, n})});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

Expected<std::vector<float>> TorchModule::baseline_animate(const Model& model, const MelFrames& mel,
                                                           std::span<const float> templ,
                                                           int64_t frames) const {
  const int64_t v = model.meta().vertex_count;
  auto r = call(m.animate, "animate",
                {mel_view(mel, model.meta().mel.n_mels), float_view(templ, {v, 3}), frames});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

}  // namespace mt::inference
