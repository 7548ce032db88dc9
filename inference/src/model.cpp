// Model (model.h) without libtorch: loading through the backend of the file's kind (backend.h),
// the template check, the steps, and the whole-sequence path: sample() and decode() as loops
// over the per-frame steps the Animator runs, the rest checked here and run by the backend.
#include <fcntl.h>

#include <atomic>

#include "backend.h"
#include "mt/core/posix.h"
#include "native_file.h"
#include "steps.h"

namespace mt::inference {
namespace {

std::atomic<ModelLoader> g_torchscript{nullptr};

Status check_size(const std::string& path, const char* what, size_t got, size_t want) {
  if (got == want) return Status::Ok();
  return Error(Errc::kInvalidArgument, path + ": " + what + " has " + std::to_string(got) +
                                           " values, expected " + std::to_string(want));
}

// TorchScript files are zip archives: "PK\3\4" first.
bool is_zip_archive(const std::string& path) {
  UniqueFd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  char head[4] = {};
  return fd.valid() && ::read(fd.get(), head, 4) == 4 && head[0] == 'P' && head[1] == 'K' &&
         head[2] == 3 && head[3] == 4;
}

}  // namespace

void set_torchscript_loader(ModelLoader loader) { g_torchscript = loader; }

Model::~Model() = default;

Expected<std::shared_ptr<const Model>> Model::load(const std::string& path,
                                                   const LoadOptions& options) {
  MT_RETURN_IF_ERROR(check_regular_file(path, "model file"));
  Expected<LoadedModel> loaded = Error(Errc::kInternal, "");
  if (is_native_file(path)) {
    loaded = load_native_model(path, options);
  } else if (ModelLoader torchscript = g_torchscript.load()) {
    loaded = torchscript(path, options);
  } else if (is_zip_archive(path)) {
    return Error(Errc::kNotSupported,
                 path +
                     ": not a device model file but a TorchScript file; this program runs "
                     "device model files only: make one with `meshtalk-lab model device " +
                     path + " --out FILE.mtd`");
  } else {
    return Error(Errc::kBadFormat,
                 path +
                     ": not a model file (neither a device model file nor a TorchScript "
                     "archive)");
  }
  if (!loaded) return loaded.error();
  auto mel = MelSpectrogram::create(loaded->meta.mel);
  if (!mel) return mel.error().context(loaded->path);
  std::shared_ptr<Model> model(new Model());
  model->mel_ = std::make_shared<const MelSpectrogram>(std::move(*mel));
  model->path_ = std::move(loaded->path);
  model->meta_ = std::move(loaded->meta);
  model->engine_ = std::move(loaded->engine);
  model->fell_back_ = loaded->fell_back;
  model->impl_ = std::move(loaded->backend);
  return std::shared_ptr<const Model>(std::move(model));
}

bool Model::native_context() const { return impl_->native_context(); }
bool Model::native_decoder() const { return impl_->native_decoder(); }
bool Model::native_audio() const { return impl_->native_audio(); }

Expected<std::unique_ptr<AudioStep>> Model::new_audio_step() const {
  return impl_->new_audio_step(*this);
}

Expected<std::unique_ptr<ContextStep>> Model::new_context_step() const {
  if (meta_.kind != ModelKind::kMeshTalk)
    return Error(Errc::kNotSupported, path_ + ": the regression baseline has no context model");
  return impl_->new_context_step(*this);
}

Expected<std::unique_ptr<DecoderStep>> Model::new_decoder_step() const {
  return impl_->new_decoder_step(*this);
}

Status Model::check_template(std::span<const float> positions, std::span<const uint32_t> triangles,
                             const std::string& origin) const {
  const size_t v = positions.size() / 3;
  if (positions.size() % 3 != 0 || v != meta_.vertex_count)
    return Error(Errc::kInvalidArgument,
                 origin + ": " + std::to_string(v) + " vertices, but the model " + path_ +
                     " animates a face of " + std::to_string(meta_.vertex_count));
  const std::string sha = topology_sha256(triangles);
  if (sha != meta_.triangles_sha256)
    return Error(Errc::kInvalidArgument, origin + ": another topology than the model's (" +
                                             std::to_string(triangles.size() / 3) +
                                             " triangles, sha256 " + sha.substr(0, 12) +
                                             "..., the model has " +
                                             std::to_string(meta_.triangle_count) + ", " +
                                             meta_.triangles_sha256.substr(0, 12) + "...)");
  return Status::Ok();
}

Expected<std::vector<float>> Model::audio_codes(std::span<const float> samples,
                                                int64_t frames) const {
  if (frames <= 0) return std::vector<float>{};
  auto mel = mel_->compute(samples);
  if (!mel) return mel.error().context(path_ + ": audio_codes");
  return impl_->audio_codes(*this, *mel, frames);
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

Expected<std::vector<float>> Model::context_logits(std::span<const int64_t> codes,
                                                   std::span<const float> audio) const {
  const int64_t a = meta_.code_size, h = meta_.heads;
  const int64_t t = h > 0 ? static_cast<int64_t>(codes.size()) / h : 0;
  MT_RETURN_IF_ERROR(check_size(path_, "codes", codes.size(), static_cast<size_t>(t * h)));
  MT_RETURN_IF_ERROR(check_size(path_, "audio codes", audio.size(), static_cast<size_t>(t * a)));
  if (t == 0) return std::vector<float>{};
  return impl_->context_logits(*this, codes, audio);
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
  return impl_->encode(*this, meshes, audio, templ);
}

Expected<std::vector<float>> Model::audio_window_code(std::span<const float> window) const {
  const int64_t w = meta_.window_frames, n = meta_.mel.n_mels;
  MT_RETURN_IF_ERROR(check_size(path_, "mel window", window.size(), static_cast<size_t>(w * n)));
  return impl_->audio_window_code(*this, window);
}

Expected<std::vector<float>> Model::baseline_animate(std::span<const float> samples,
                                                     std::span<const float> templ,
                                                     int64_t frames) const {
  if (meta_.kind != ModelKind::kRegressionBaseline)
    return Error(Errc::kInvalidArgument, path_ + ": not a regression baseline");
  const int64_t v = meta_.vertex_count;
  MT_RETURN_IF_ERROR(check_size(path_, "template", templ.size(), static_cast<size_t>(v * 3)));
  if (frames <= 0) return std::vector<float>{};
  auto mel = mel_->compute(samples);
  if (!mel) return mel.error().context(path_ + ": baseline_animate");
  return impl_->baseline_animate(*this, *mel, templ, frames);
}

}  // namespace mt::inference
