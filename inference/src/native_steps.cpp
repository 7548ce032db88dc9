#include "native_steps.h"

#include <cmath>

namespace mt::inference {
namespace {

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

// The context step, all of it native (int8 weights): the history of each layer's inputs is
// the state, zeros at the start (TorchScript's context_initial_state).
class NativeContextStep final : public ContextStep {
 public:
  explicit NativeContextStep(std::shared_ptr<const ContextWeights> w) : heads_(std::move(w)) {
    const ContextWeights& c = heads_.weights();
    row_ = static_cast<size_t>(c.heads) * c.hidden;
    history_.assign(static_cast<size_t>(c.layers) * c.history * row_, 0.0f);
    bases_.resize(static_cast<size_t>(c.layers) * row_);
    oa_.resize(static_cast<size_t>(c.heads) * c.classes);
    logits_.resize(oa_.size());
    now_.resize(bases_.size());
  }
  void reset() override {
    std::fill(history_.begin(), history_.end(), 0.0f);
    heads_.reset();
  }
  Status step(std::span<const float> audio_code, std::span<const float> gumbel,
              std::span<int64_t> codes) override {
    heads_.bases(audio_code, history_, bases_, oa_);
    heads_.step(bases_, oa_, gumbel, codes, logits_, now_);
    push_history(history_, now_, heads_.weights().layers, row_);
    return Status::Ok();
  }

 private:
  ContextHeads heads_;
  size_t row_ = 0;
  std::vector<float> history_, bases_, oa_, logits_, now_;
};

class NativeDecoderStep final : public DecoderStep {
 public:
  NativeDecoderStep(std::string path, std::shared_ptr<const DecoderWeights> w)
      : path_(std::move(path)), decoder_(std::move(w)) {}
  Status set_template(std::span<const float> positions) override {
    if (!decoder_.set_template(decoder_.weights().encode_template(positions)))
      return Error(Errc::kInternal, path_ + ": the template code does not fit the decoder");
    return Status::Ok();
  }
  void reset() override { decoder_.reset(); }
  Status step(std::span<const int64_t> codes, std::span<const float>,
              std::span<float> mesh) override {
    decoder_.step(codes, mesh);
    return Status::Ok();
  }

 private:
  std::string path_;
  NativeDecoder decoder_;
};

}  // namespace

std::unique_ptr<AudioStep> native_audio_step(std::shared_ptr<const AudioWeights> w,
                                             const ModelMeta& meta) {
  const std::vector<float> silence(static_cast<size_t>(meta.mel.n_mels),
                                   static_cast<float>(std::log(meta.mel.log_offset)));
  return std::make_unique<NativeAudioStep>(std::move(w), silence);
}

std::unique_ptr<ContextStep> native_context_step(std::shared_ptr<const ContextWeights> w) {
  return std::make_unique<NativeContextStep>(std::move(w));
}

std::unique_ptr<DecoderStep> native_decoder_step(const std::string& path,
                                                 std::shared_ptr<const DecoderWeights> w) {
  return std::make_unique<NativeDecoderStep>(path, std::move(w));
}

}  // namespace mt::inference
