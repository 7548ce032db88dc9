// The per-frame steps (steps.h), each in its TorchScript and its native implementation, and
// Model::new_*_step(), which make the one load() chose (libtorch). See torch_module.h.
#include <cmath>
#include <cstring>
#include <utility>

#include "steps.h"
#include "torch_module.h"

namespace mt::inference {
namespace {

// Runs `body` (a Status()) with libtorch's exceptions, which a TorchScript method's result of
// an unexpected type throws, turned into kInternal errors naming the file and the step.
template <typename F>
Status guarded(const std::string& path, const char* what, F&& body) {
  try {
    return body();
  } catch (const std::exception& e) {
    return Error(Errc::kInternal, path + ": " + what + ": " + torch_message(e));
  }
}

// Copies a method's tensor result into out, which must have its size.
Status copy_out(const std::string& path, const char* what, const torch::Tensor& t,
                std::span<float> out) {
  const torch::Tensor c = t.to(torch::kFloat32).contiguous();
  if (static_cast<size_t>(c.numel()) != out.size())
    return Error(Errc::kCorrupt, path + ": " + what + " gave " + std::to_string(c.numel()) +
                                     " values, expected " + std::to_string(out.size()));
  std::memcpy(out.data(), c.data_ptr<float>(), sizeof(float) * out.size());
  return Status::Ok();
}

// ---------------------------------------------------------------- audio encoder

class TorchAudioStep final : public AudioStep {
 public:
  TorchAudioStep(const TorchModule& impl, int n_mels, torch::Tensor initial)
      : impl_(impl), n_mels_(n_mels), initial_(std::move(initial)), state_(initial_) {}
  void reset() override { state_ = initial_; }
  Status step(std::span<const float> mel, std::span<float> code) override {
    return guarded(impl_.path, "audio_push", [&]() -> Status {
      auto pushed =
          impl_.call(impl_.audio_push, "audio_push", {float_view(mel, {n_mels_}), state_});
      if (!pushed) return pushed.error();
      const auto& out = pushed->toTupleRef().elements();
      state_ = out[1].toTensor();
      if (code.empty()) return Status::Ok();
      return copy_out(impl_.path, "audio_push", out[0].toTensor(), code);
    });
  }

 private:
  const TorchModule& impl_;
  int64_t n_mels_;
  torch::Tensor initial_, state_;
};

class NativeAudioStep final : public AudioStep {
 public:
  NativeAudioStep(std::shared_ptr<const AudioWeights> w, std::span<const float> silence)
      : audio_(w), initial_(audio_.initial_state(silence, w->window)), state_(initial_) {}
  void reset() override { state_ = initial_; }  // same size: no allocation
  Status step(std::span<const float> mel, std::span<float> code) override {
    audio_.step(mel, state_, code);
    return Status::Ok();
  }

 private:
  NativeAudio audio_;
  std::vector<float> initial_, state_;
};

// ---------------------------------------------------------------- context model

class TorchContextStep final : public ContextStep {
 public:
  TorchContextStep(const TorchModule& impl, const ModelMeta& meta, torch::Tensor initial)
      : impl_(impl),
        a_(meta.code_size),
        h_(meta.heads),
        c_(meta.classes),
        initial_(std::move(initial)),
        state_(initial_) {}
  void reset() override { state_ = initial_; }
  Status step(std::span<const float> audio_code, std::span<const float> gumbel,
              std::span<int64_t> codes) override {
    return guarded(impl_.path, "context_step", [&]() -> Status {
      auto r = impl_.call(impl_.context_step, "context_step",
                          {float_view(audio_code, {a_}), float_view(gumbel, {h_, c_}), state_});
      if (!r) return r.error();
      const auto& out = r->toTupleRef().elements();
      const torch::Tensor got = out[0].toTensor().to(torch::kInt64).contiguous();
      if (got.numel() != h_)
        return Error(Errc::kCorrupt, impl_.path + ": context_step gave " +
                                         std::to_string(got.numel()) +
                                         " codes, not H=" + std::to_string(h_));
      std::memcpy(codes.data(), got.data_ptr<int64_t>(), sizeof(int64_t) * codes.size());
      state_ = out[2].toTensor();
      return Status::Ok();
    });
  }

 private:
  const TorchModule& impl_;
  int64_t a_, h_, c_;
  torch::Tensor initial_, state_;
};

// The native head loop (context_heads.h); the codes-independent part natively (int8 files) or
// from TorchScript's context_bases (float files, whose float products libtorch does as fast).
class NativeContextStep final : public ContextStep {
 public:
  NativeContextStep(const TorchModule& impl, const ModelMeta& meta, const torch::Tensor& initial)
      : impl_(impl),
        heads_(impl.native_context),
        a_(meta.code_size),
        shape_(initial.sizes().vec()),
        initial_(to_vector<float>(initial)),
        history_(initial_) {
    const ContextWeights& w = heads_.weights();
    bases_.resize(static_cast<size_t>(w.layers) * w.heads * w.hidden);
    oa_.resize(static_cast<size_t>(w.heads) * w.classes);
    logits_.resize(oa_.size());
    now_.resize(bases_.size());
  }
  void reset() override {
    history_ = initial_;  // same size: no allocation
    heads_.reset();
  }
  Status step(std::span<const float> audio_code, std::span<const float> gumbel,
              std::span<int64_t> codes) override {
    const ContextWeights& w = heads_.weights();
    if (w.native_bases()) {
      heads_.bases(audio_code, history_, bases_, oa_);
    } else {
      const Status got = guarded(impl_.path, "context_bases", [&]() -> Status {
        auto b = impl_.call(impl_.context_bases, "context_bases",
                            {float_view(audio_code, {a_}), float_view(history_, shape_)});
        if (!b) return b.error();
        const auto& out = b->toTupleRef().elements();
        MT_RETURN_IF_ERROR(copy_out(impl_.path, "context_bases", out[0].toTensor(), bases_));
        return copy_out(impl_.path, "context_bases", out[1].toTensor(), oa_);
      });
      if (!got.ok()) return got;
    }
    heads_.step(bases_, oa_, gumbel, codes, logits_, now_);
    // The history [layers, frames, H*D]: drop each layer's oldest frame, append this one.
    const size_t row = static_cast<size_t>(w.heads) * w.hidden;
    const size_t layers = static_cast<size_t>(w.layers);
    const size_t frames = history_.size() / (row * layers);
    for (size_t l = 0; l < layers; ++l) {
      float* layer = history_.data() + l * frames * row;
      std::memmove(layer, layer + row, sizeof(float) * row * (frames - 1));
      std::memcpy(layer + row * (frames - 1), now_.data() + l * row, sizeof(float) * row);
    }
    return Status::Ok();
  }

 private:
  const TorchModule& impl_;
  ContextHeads heads_;
  int64_t a_;
  std::vector<int64_t> shape_;
  std::vector<float> initial_, history_, bases_, oa_, logits_, now_;
};

// ---------------------------------------------------------------- decoder

// The template's code (encode_template), which both decoder steps read.
Expected<torch::Tensor> template_code(const TorchModule& impl, std::span<const float> positions) {
  const int64_t v = static_cast<int64_t>(positions.size() / 3);
  // clone(): the template code must not alias the caller's buffer.
  return impl.call_tensor(impl.encode_template, "encode_template",
                          {float_view(positions, {v, 3}).clone()});
}

class TorchDecoderStep final : public DecoderStep {
 public:
  TorchDecoderStep(const TorchModule& impl, const ModelMeta& meta, torch::Tensor initial)
      : impl_(impl),
        baseline_(meta.kind == ModelKind::kRegressionBaseline),
        a_(meta.code_size),
        h_(meta.heads),
        initial_(std::move(initial)),
        state_(initial_) {}
  Status set_template(std::span<const float> positions) override {
    auto code = template_code(impl_, positions);
    if (!code) return code.error();
    template_code_ = *code;
    return Status::Ok();
  }
  void reset() override { state_ = initial_; }
  Status step(std::span<const int64_t> codes, std::span<const float> audio_code,
              std::span<float> mesh) override {
    return guarded(impl_.path, "decode_step", [&]() -> Status {
      torch::Tensor input = baseline_ ? float_view(audio_code, {a_}) : long_view(codes, {h_});
      auto r = impl_.call(impl_.decode_step, "decode_step", {input, template_code_, state_});
      if (!r) return r.error();
      const auto& out = r->toTupleRef().elements();
      state_ = out[1].toTensor();
      return copy_out(impl_.path, "decode_step", out[0].toTensor(), mesh);
    });
  }

 private:
  const TorchModule& impl_;
  bool baseline_;
  int64_t a_, h_;
  torch::Tensor initial_, state_, template_code_;
};

class NativeDecoderStep final : public DecoderStep {
 public:
  explicit NativeDecoderStep(const TorchModule& impl)
      : impl_(impl), decoder_(impl.native_decoder) {}
  Status set_template(std::span<const float> positions) override {
    auto code = template_code(impl_, positions);
    if (!code) return code.error();
    if (!decoder_.set_template(to_vector<float>(*code)))
      return Error(Errc::kCorrupt, impl_.path +
                                       ": encode_template gave a code of another "
                                       "size than the decoder's layout");
    return Status::Ok();
  }
  void reset() override { decoder_.reset(); }
  Status step(std::span<const int64_t> codes, std::span<const float>,
              std::span<float> mesh) override {
    decoder_.step(codes, mesh);
    return Status::Ok();
  }

 private:
  const TorchModule& impl_;
  NativeDecoder decoder_;
};

}  // namespace

Expected<std::unique_ptr<AudioStep>> Model::new_audio_step() const {
  const TorchModule& impl = *impl_;
  auto initial = impl.call_tensor(impl.audio_initial_state, "audio_initial_state", {});
  if (!initial) return initial.error();
  if (!impl.native_audio)
    return std::unique_ptr<AudioStep>(
        std::make_unique<TorchAudioStep>(impl, meta_.mel.n_mels, *initial));
  const AudioWeights& w = *impl.native_audio;
  if (initial->numel() != w.state_size())
    return Error(Errc::kCorrupt, path_ + ": audio state of " + std::to_string(initial->numel()) +
                                     " values, the encoder's layers need " +
                                     std::to_string(w.state_size()));
  const std::vector<float> silence(static_cast<size_t>(meta_.mel.n_mels),
                                   static_cast<float>(std::log(meta_.mel.log_offset)));
  return std::unique_ptr<AudioStep>(std::make_unique<NativeAudioStep>(impl.native_audio, silence));
}

Expected<std::unique_ptr<ContextStep>> Model::new_context_step() const {
  if (meta_.kind != ModelKind::kMeshTalk)
    return Error(Errc::kNotSupported, path_ + ": the regression baseline has no context model");
  const TorchModule& impl = *impl_;
  auto initial = impl.call_tensor(impl.context_initial_state, "context_initial_state", {});
  if (!initial) return initial.error();
  if (!impl.native_context)
    return std::unique_ptr<ContextStep>(std::make_unique<TorchContextStep>(impl, meta_, *initial));
  const ContextWeights& w = *impl.native_context;
  const int64_t per_frame = int64_t{w.layers} * w.heads * w.hidden;
  const int64_t n = initial->numel();
  if (n == 0 || n % per_frame != 0 || (w.native_bases() && n != per_frame * w.history))
    return Error(Errc::kCorrupt, path_ + ": context state of " + std::to_string(n) +
                                     " values is not a history of " + std::to_string(per_frame));
  return std::unique_ptr<ContextStep>(std::make_unique<NativeContextStep>(impl, meta_, *initial));
}

Expected<std::unique_ptr<DecoderStep>> Model::new_decoder_step() const {
  const TorchModule& impl = *impl_;
  if (impl.native_decoder)
    return std::unique_ptr<DecoderStep>(std::make_unique<NativeDecoderStep>(impl));
  auto initial = impl.call_tensor(impl.decoder_initial_state, "decoder_initial_state", {});
  if (!initial) return initial.error();
  return std::unique_ptr<DecoderStep>(std::make_unique<TorchDecoderStep>(impl, meta_, *initial));
}

}  // namespace mt::inference
