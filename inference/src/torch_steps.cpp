// The per-frame steps (steps.h) of a TorchScript file: TorchScript's methods, or the native
// steps (native_steps.h) where load() chose them (libtorch). See torch_module.h.
#include <cmath>
#include <cstring>
#include <utility>

#include "native_steps.h"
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
          impl_.call(impl_.m.audio_push, "audio_push", {float_view(mel, {n_mels_}), state_});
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
      auto r = impl_.call(impl_.m.context_step, "context_step",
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

// Float files: the native head loop (context_heads.h) on the codes-independent part from
// TorchScript's context_bases (whose float products libtorch does as fast). int8 files run
// native_context_step (native_steps.h) instead.
class FloatContextStep final : public ContextStep {
 public:
  FloatContextStep(const TorchModule& impl, const ModelMeta& meta, const torch::Tensor& initial)
      : impl_(impl),
        heads_(impl.context_weights),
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
    const Status got = guarded(impl_.path, "context_bases", [&]() -> Status {
      auto b = impl_.call(impl_.m.context_bases, "context_bases",
                          {float_view(audio_code, {a_}), float_view(history_, shape_)});
      if (!b) return b.error();
      const auto& out = b->toTupleRef().elements();
      MT_RETURN_IF_ERROR(copy_out(impl_.path, "context_bases", out[0].toTensor(), bases_));
      return copy_out(impl_.path, "context_bases", out[1].toTensor(), oa_);
    });
    if (!got.ok()) return got;
    const ContextWeights& w = heads_.weights();
    heads_.step(bases_, oa_, gumbel, codes, logits_, now_);
    push_history(history_, now_, w.layers, static_cast<size_t>(w.heads) * w.hidden);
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

// The template's code (TorchScript's encode_template), which TorchDecoderStep reads.
Expected<torch::Tensor> template_code(const TorchModule& impl, std::span<const float> positions) {
  const int64_t v = static_cast<int64_t>(positions.size() / 3);
  // clone(): the template code must not alias the caller's buffer.
  return impl.call_tensor(impl.m.encode_template, "encode_template",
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
      auto r = impl_.call(impl_.m.decode_step, "decode_step", {input, template_code_, state_});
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

}  // namespace

Expected<std::unique_ptr<AudioStep>> TorchModule::new_audio_step(const Model& model) const {
  const ModelMeta& meta = model.meta();
  auto initial = call_tensor(m.audio_initial_state, "audio_initial_state", {});
  if (!initial) return initial.error();
  if (!audio_weights)
    return std::unique_ptr<AudioStep>(
        std::make_unique<TorchAudioStep>(*this, meta.mel.n_mels, *initial));
  if (initial->numel() != audio_weights->state_size())
    return Error(Errc::kCorrupt, path + ": audio state of " + std::to_string(initial->numel()) +
                                     " values, the encoder's layers need " +
                                     std::to_string(audio_weights->state_size()));
  return native_audio_step(audio_weights, meta);
}

Expected<std::unique_ptr<ContextStep>> TorchModule::new_context_step(const Model& model) const {
  const ModelMeta& meta = model.meta();
  auto initial = call_tensor(m.context_initial_state, "context_initial_state", {});
  if (!initial) return initial.error();
  if (!context_weights)
    return std::unique_ptr<ContextStep>(std::make_unique<TorchContextStep>(*this, meta, *initial));
  const ContextWeights& w = *context_weights;
  const int64_t per_frame = int64_t{w.layers} * w.heads * w.hidden;
  const int64_t n = initial->numel();
  if (n == 0 || n % per_frame != 0 || (w.native_bases() && n != per_frame * w.history))
    return Error(Errc::kCorrupt, path + ": context state of " + std::to_string(n) +
                                     " values is not a history of " + std::to_string(per_frame));
  if (w.native_bases()) return native_context_step(context_weights);
  return std::unique_ptr<ContextStep>(std::make_unique<FloatContextStep>(*this, meta, *initial));
}

Expected<std::unique_ptr<DecoderStep>> TorchModule::new_decoder_step(const Model& model) const {
  if (decoder_weights) return native_decoder_step(path, decoder_weights);
  auto initial = call_tensor(m.decoder_initial_state, "decoder_initial_state", {});
  if (!initial) return initial.error();
  return std::unique_ptr<DecoderStep>(
      std::make_unique<TorchDecoderStep>(*this, model.meta(), *initial));
}

}  // namespace mt::inference
