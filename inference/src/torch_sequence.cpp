// The whole-sequence path (libtorch): audio codes, logits and the encoder from TorchScript's
// sequence methods; sample() and decode() as loops over the per-frame steps (steps.h), the
// ones the Animator runs. See torch_module.h.
#include "steps.h"
#include "torch_module.h"

namespace mt::inference {

namespace {

Status check_size(const std::string& path, const char* what, size_t got, size_t want) {
  if (got == want) return Status::Ok();
  return Error(Errc::kInvalidArgument, path + ": " + what + " has " + std::to_string(got) +
                                           " values, expected " + std::to_string(want));
}

// The utterance's log-mel as an M×n_mels tensor over `*held` (which must outlive its use).
Expected<torch::Tensor> log_mel(const MelSpectrogram& spec, std::span<const float> samples,
                                const std::string& what, MelFrames* held) {
  auto mel = spec.compute(samples);
  if (!mel) return mel.error().context(what);
  *held = std::move(*mel);
  const int64_t n = spec.settings().n_mels, m = held->n_frames();
  return m > 0 ? float_view(held->data, {m, n}) : torch::zeros({0, n});
}

}  // namespace

Expected<std::vector<float>> Model::audio_codes(std::span<const float> samples,
                                                int64_t frames) const {
  if (frames <= 0) return std::vector<float>{};
  MelFrames mel;
  auto t = log_mel(*mel_, samples, path_ + ": audio_codes", &mel);
  if (!t) return t.error();
  auto r = impl_->call(impl_->audio_codes, "audio_codes", {*t, frames});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

Expected<std::vector<int64_t>> Model::sample(std::span<const float> codes,
                                             std::span<const float> gumbel) const {
  const int64_t a = meta_.code_size, h = meta_.heads, c = meta_.classes;
  const int64_t t = a > 0 ? static_cast<int64_t>(codes.size()) / a : 0;
  MT_RETURN_IF_ERROR(check_size(path_, "audio codes", codes.size(), static_cast<size_t>(t * a)));
  MT_RETURN_IF_ERROR(check_size(path_, "gumbel", gumbel.size(), static_cast<size_t>(t * h * c)));
  if (t == 0) return std::vector<int64_t>{};
  auto step = new_context_step();  // the Animator's, frame after frame
  if (!step) return step.error();
  std::vector<int64_t> out(static_cast<size_t>(t * h));
  for (int64_t i = 0; i < t; ++i)
    MT_RETURN_IF_ERROR((*step)->step(
        codes.subspan(static_cast<size_t>(i * a), static_cast<size_t>(a)),
        gumbel.subspan(static_cast<size_t>(i * h * c), static_cast<size_t>(h * c)),
        std::span<int64_t>(out).subspan(static_cast<size_t>(i * h), static_cast<size_t>(h))));
  return out;
}

Expected<std::vector<float>> Model::context_logits(std::span<const int64_t> codes,
                                                   std::span<const float> audio) const {
  const int64_t a = meta_.code_size, h = meta_.heads;
  const int64_t t = static_cast<int64_t>(codes.size()) / h;
  MT_RETURN_IF_ERROR(check_size(path_, "audio codes", audio.size(), static_cast<size_t>(t * a)));
  if (t == 0) return std::vector<float>{};
  auto r = impl_->call(impl_->context_logits, "context_logits",
                       {long_view(codes, {t, h}), float_view(audio, {t, a})});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

Expected<std::vector<int64_t>> Model::encode(std::span<const float> meshes,
                                             std::span<const float> audio,
                                             std::span<const float> templ) const {
  const int64_t v = meta_.vertex_count, a = meta_.code_size;
  const int64_t t = static_cast<int64_t>(meshes.size()) / (v * 3);
  MT_RETURN_IF_ERROR(check_size(path_, "meshes", meshes.size(), static_cast<size_t>(t * v * 3)));
  MT_RETURN_IF_ERROR(check_size(path_, "audio codes", audio.size(), static_cast<size_t>(t * a)));
  MT_RETURN_IF_ERROR(check_size(path_, "template", templ.size(), static_cast<size_t>(v * 3)));
  if (t == 0) return std::vector<int64_t>{};
  auto r = impl_->call(
      impl_->encode, "encode",
      {float_view(meshes, {t, v, 3}), float_view(audio, {t, a}), float_view(templ, {v, 3})});
  if (!r) return r.error();
  return to_vector<int64_t>(r->toTensor());
}

Expected<std::vector<float>> Model::decode(std::span<const int64_t> codes,
                                           std::span<const float> templ) const {
  if (meta_.kind != ModelKind::kMeshTalk)
    return Error(Errc::kInvalidArgument, path_ + ": decode: the regression baseline has no codes");
  const int64_t v = meta_.vertex_count, h = meta_.heads;
  const int64_t t = static_cast<int64_t>(codes.size()) / h;
  MT_RETURN_IF_ERROR(check_size(path_, "codes", codes.size(), static_cast<size_t>(t * h)));
  MT_RETURN_IF_ERROR(check_size(path_, "template", templ.size(), static_cast<size_t>(v * 3)));
  if (t == 0) return std::vector<float>{};
  for (int64_t code : codes)
    if (code < 0 || code >= meta_.classes)
      return Error(Errc::kInvalidArgument, path_ + ": decode: code " + std::to_string(code) +
                                               " is not below " + std::to_string(meta_.classes));
  auto step = new_decoder_step();  // the Animator's, frame after frame
  if (!step) return step.error();
  MT_RETURN_IF_ERROR((*step)->set_template(templ));
  std::vector<float> out(static_cast<size_t>(t * v * 3));
  for (int64_t i = 0; i < t; ++i)
    MT_RETURN_IF_ERROR((*step)->step(
        codes.subspan(static_cast<size_t>(i * h), static_cast<size_t>(h)), {},
        std::span<float>(out).subspan(static_cast<size_t>(i * v * 3), static_cast<size_t>(v * 3))));
  return out;
}

Expected<std::vector<float>> Model::audio_window_code(std::span<const float> window) const {
  const int64_t w = meta_.window_frames, n = meta_.mel.n_mels;
  MT_RETURN_IF_ERROR(check_size(path_, "mel window", window.size(), static_cast<size_t>(w * n)));
  auto r = impl_->call(impl_->audio_window_code, "audio_window_code", {float_view(window, {w, n})});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

Expected<std::vector<float>> Model::baseline_animate(std::span<const float> samples,
                                                     std::span<const float> templ,
                                                     int64_t frames) const {
  if (meta_.kind != ModelKind::kRegressionBaseline)
    return Error(Errc::kInvalidArgument, path_ + ": not a regression baseline");
  const int64_t v = meta_.vertex_count;
  MT_RETURN_IF_ERROR(check_size(path_, "template", templ.size(), static_cast<size_t>(v * 3)));
  if (frames <= 0) return std::vector<float>{};
  MelFrames mel;
  auto t = log_mel(*mel_, samples, path_ + ": baseline_animate", &mel);
  if (!t) return t.error();
  auto r = impl_->call(impl_->animate, "animate", {*t, float_view(templ, {v, 3}), frames});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

}  // namespace mt::inference
