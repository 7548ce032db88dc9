// Device model files (native_file.h, native_weights.h): the model's steps on the native int8
// kernels, without libtorch. What meshtalkd runs. See backend.h.
#include "backend.h"
#include "mt/inference/blendshapes.h"
#include "native_steps.h"
#include "native_weights.h"

namespace mt::inference {
namespace {

class NativeBackend final : public ModelBackend {
 public:
  NativeBackend(std::shared_ptr<const NativeFile> file, NativeWeights w)
      : file_(std::move(file)), w_(std::move(w)) {}

  bool native_context() const override { return true; }
  bool native_decoder() const override { return true; }
  bool native_audio() const override { return true; }

  Expected<std::unique_ptr<AudioStep>> new_audio_step(const Model& m) const override {
    return native_audio_step(w_.audio, m.meta());
  }
  Expected<std::unique_ptr<ContextStep>> new_context_step(const Model&) const override {
    return native_context_step(w_.context);
  }
  Expected<std::unique_ptr<DecoderStep>> new_decoder_step(const Model& m) const override {
    return native_decoder_step(m.path(), w_.decoder);
  }

  Expected<std::vector<float>> audio_codes(const Model& m, const MelFrames&,
                                           int64_t) const override {
    return unsupported(m, "audio_codes");
  }
  Expected<std::vector<float>> context_logits(const Model& m, std::span<const int64_t>,
                                              std::span<const float>) const override {
    return unsupported(m, "context_logits");
  }
  Expected<std::vector<int64_t>> encode(const Model& m, std::span<const float>,
                                        std::span<const float>,
                                        std::span<const float>) const override {
    return unsupported(m, "encode");
  }
  Expected<std::vector<float>> audio_window_code(const Model& m,
                                                 std::span<const float>) const override {
    return unsupported(m, "audio_window_code");
  }
  Expected<std::vector<float>> baseline_animate(const Model& m, const MelFrames&,
                                                std::span<const float>, int64_t) const override {
    return unsupported(m, "baseline_animate");
  }

 private:
  static Error unsupported(const Model& m, const char* what) {
    return Error(Errc::kNotSupported, m.path() + ": " + what +
                                          ": a device model file holds the streaming steps only; "
                                          "use the TorchScript file it was made from");
  }
  std::shared_ptr<const NativeFile> file_;
  NativeWeights w_;
};

}  // namespace

Expected<LoadedModel> load_native_model(const std::string& path, const LoadOptions& options) {
  if (!options.engine.empty())
    return Error(Errc::kInvalidArgument,
                 path + ": engine " + options.engine +
                     " was asked for, but a device model file runs on the native int8 "
                     "kernels, not on a libtorch quantized engine");
  auto file = NativeFile::open(path);
  if (!file) return file.error();
  if (is_expression_basis_meta((*file)->meta_json()))
    return Error(Errc::kBadFormat, path +
                                       ": the face model's expression shapes (expressions.bin, "
                                       "what the blendshape solver fits), not a model");
  auto meta = parse_model_meta((*file)->meta_json(), path);
  if (!meta) return meta.error();
  auto w = read_native_model(*file, *meta);
  if (!w) return w.error();
  LoadedModel m;
  m.path = path;
  m.meta = std::move(*meta);
  m.engine = "native";
  m.backend = std::make_unique<NativeBackend>(*file, std::move(*w));
  return m;
}

}  // namespace mt::inference
