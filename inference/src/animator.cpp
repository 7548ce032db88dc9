// The streaming Animator (libtorch). Contract: include/mt/inference/animator.h.
#include "mt/inference/animator.h"

#include <cmath>
#include <cstring>

#include "mt/core/clock.h"
#include "mt/inference/gumbel.h"
#include "torch_model.h"

namespace mt::inference {

struct Animator::State {
  explicit State(StreamingMel m) : mel(std::move(m)) {}
  StreamingMel mel;
  torch::Tensor audio, context, decoder, template_code;
  torch::Tensor audio_initial, context_initial, decoder_initial;
  std::vector<float> gumbel;     // H×C
  std::vector<float> silence;    // n_mels × ln(log_offset)
  std::vector<float> positions;  // V×3 of the last frame
  std::vector<int64_t> codes;    // H of the last frame
  // The native context step (Model::native_context()) and its buffers.
  std::unique_ptr<ContextHeads> heads;
  std::unique_ptr<NativeContextScratch> scratch;
  // The native decoder step (Model::native_decoder()).
  std::unique_ptr<NativeDecoder> decoder_native;
  // The native audio step (Model::native_audio()): its state and this frame's code.
  std::unique_ptr<NativeAudio> audio_native;
  std::vector<float> audio_state, audio_state_initial, audio_code;
};

namespace {

constexpr int kWarmupFrames = 4;  // TorchScript's profiling executor optimises after a few runs

Expected<torch::Tensor> tensor_of(Expected<c10::IValue> v) {
  if (!v) return v.error();
  return v->toTensor();
}

}  // namespace

Animator::~Animator() = default;

Expected<std::unique_ptr<Animator>> Animator::create(std::shared_ptr<const Model> model,
                                                     std::span<const float> template_positions,
                                                     const AnimatorOptions& options) {
  if (!model) return Error(Errc::kInvalidArgument, "Animator: no model");
  const ModelMeta& meta = model->meta();
  auto mel = StreamingMel::create(meta.mel);
  if (!mel) return mel.error();
  std::unique_ptr<Animator> a(new Animator());
  a->model_ = std::move(model);
  a->options_ = options;
  a->state_ = std::make_unique<State>(std::move(*mel));
  State& s = *a->state_;
  const Model::Impl& impl = a->model_->impl();
  s.silence.assign(static_cast<size_t>(meta.mel.n_mels),
                   static_cast<float>(std::log(meta.mel.log_offset)));

  auto audio0 = tensor_of(impl.call(impl.audio_initial_state, "audio_initial_state", {}));
  if (!audio0) return audio0.error();
  auto dec0 = tensor_of(impl.call(impl.decoder_initial_state, "decoder_initial_state", {}));
  if (!dec0) return dec0.error();
  s.audio_initial = *audio0;
  s.decoder_initial = *dec0;
  if (impl.native_audio) {
    const AudioWeights& w = *impl.native_audio;
    if (audio0->numel() != w.state_size())
      return Error(Errc::kCorrupt, a->model_->path() + ": audio state of " +
                                            std::to_string(audio0->numel()) +
                                            " values, the encoder's layers need " +
                                            std::to_string(w.state_size()));
    s.audio_native = std::make_unique<NativeAudio>(impl.native_audio);
    s.audio_state_initial = s.audio_native->initial_state(s.silence, w.window);
    s.audio_code.resize(static_cast<size_t>(w.code_size()));
  }
  if (meta.kind == ModelKind::kMeshTalk) {
    auto ctx0 = tensor_of(impl.call(impl.context_initial_state, "context_initial_state", {}));
    if (!ctx0) return ctx0.error();
    s.context_initial = ctx0->to(torch::kFloat32).contiguous();
    if (impl.native_context) {
      const ContextWeights& w = *impl.native_context;
      const int64_t per_frame = int64_t{w.layers} * w.heads * w.hidden;
      if (s.context_initial.numel() % per_frame != 0 || s.context_initial.numel() == 0 ||
          (w.native_bases() && s.context_initial.numel() != per_frame * w.history))
        return Error(Errc::kCorrupt, a->model_->path() + ": context state of " +
                                              std::to_string(s.context_initial.numel()) +
                                              " values is not a history of " +
                                              std::to_string(per_frame));
      s.heads = std::make_unique<ContextHeads>(impl.native_context);
      s.scratch = std::make_unique<NativeContextScratch>(w);
      s.codes.resize(static_cast<size_t>(w.heads));
    }
    s.gumbel.assign(static_cast<size_t>(meta.heads) * static_cast<size_t>(meta.classes), 0.0f);
    if (impl.native_decoder) s.decoder_native = std::make_unique<NativeDecoder>(impl.native_decoder);
  }
  MT_RETURN_IF_ERROR(a->set_template(template_positions));
  a->reset();
  // Warm-up on silence, so that the first real frames do not pay for graph optimisation.
  const FrameCallback ignore = [](const AnimatedFrame&) {};
  for (int64_t j = 0; a->next_frame_ < kWarmupFrames; ++j)
    MT_RETURN_IF_ERROR(a->on_mel(s.silence, ignore));
  a->reset();
  a->clear_timings();
  return a;
}

Status Animator::set_template(std::span<const float> positions) {
  const ModelMeta& meta = model_->meta();
  if (positions.size() != static_cast<size_t>(meta.vertex_count) * 3)
    return Error(Errc::kInvalidArgument, "template has " +
                                                  std::to_string(positions.size() / 3) +
                                                  " vertices, the model " + model_->path() +
                                                  " animates " + std::to_string(meta.vertex_count));
  for (size_t i = 0; i < positions.size(); ++i)
    if (!std::isfinite(positions[i]))
      return Error(Errc::kInvalidArgument,
                        "template vertex " + std::to_string(i / 3) + " is not finite");
  const Model::Impl& impl = model_->impl();
  // clone(): the template code must not alias the caller's buffer.
  auto code = tensor_of(impl.call(impl.encode_template, "encode_template",
                                  {float_view(positions, {meta.vertex_count, 3}).clone()}));
  if (!code) return code.error();
  if (state_->decoder_native && !state_->decoder_native->set_template(to_vector<float>(*code)))
    return Error(Errc::kCorrupt, model_->path() + ": encode_template gave a code of another "
                                                       "size than the decoder's layout");
  state_->template_code = *code;
  state_->positions.assign(positions.begin(), positions.end());
  return Status::Ok();
}

void Animator::reset() {
  State& s = *state_;
  s.mel.reset();
  s.audio = s.audio_initial;
  s.audio_state = s.audio_state_initial;
  // The native step writes the history in place: its own copy.
  s.context = s.heads ? s.context_initial.clone() : s.context_initial;
  if (s.heads) s.heads->reset();
  s.decoder = s.decoder_initial;
  if (s.decoder_native) s.decoder_native->reset();
  next_frame_ = 0;
  next_mel_ = 0;
  block_count_ = 0;
}

int64_t Animator::samples_pushed() const { return state_->mel.samples_pushed(); }

int64_t Animator::latency_samples() const {
  const ModelMeta& m = model_->meta();
  return int64_t{m.lookahead_frames} * m.mel.hop + m.mel.lookahead_samples();
}

int64_t Animator::capture_ns_of(int64_t sample) const {
  const int64_t n = std::min<int64_t>(block_count_, kBlocks);
  if (n == 0) return 0;
  const BlockTime* found = nullptr;
  for (int64_t k = 0; k < n; ++k) {
    const BlockTime& b = blocks_[static_cast<size_t>((block_count_ - 1 - k) % kBlocks)];
    found = &b;
    if (b.sample <= sample) break;
  }
  if (found->ns == 0) return 0;
  const int64_t rate = model_->meta().sample_rate;
  return found->ns + (sample - found->sample) * 1'000'000'000 / rate;
}

Status Animator::push(std::span<const float> samples, int64_t capture_ns,
                      const FrameCallback& on_frame) {
  for (size_t i = 0; i < samples.size(); ++i)
    if (!std::isfinite(samples[i]))
      return Error(Errc::kInvalidArgument,
                        "audio sample " + std::to_string(i) + " of the block is not finite");
  if (samples.empty()) return Status::Ok();
  blocks_[static_cast<size_t>(block_count_ % kBlocks)] = {state_->mel.samples_pushed(), capture_ns};
  ++block_count_;
  Status failed;
  int64_t inner_ns = 0;  // spent in on_mel, so not mel
  const int64_t start = monotonic_now_ns();
  state_->mel.push(samples, [&](int64_t, std::span<const float> mel) {
    const int64_t t0 = monotonic_now_ns();
    if (failed.ok()) failed = on_mel(mel, on_frame);
    inner_ns += monotonic_now_ns() - t0;
  });
  timings_.mel_ns += monotonic_now_ns() - start - inner_ns;
  if (!failed.ok()) {
    reset();
    return failed;
  }
  return Status::Ok();
}

Status Animator::finish(const FrameCallback& on_frame) {
  const int64_t owed = model_->meta().frames_for_samples(state_->mel.samples_pushed());
  while (next_frame_ < owed) {
    Status st = on_mel(state_->silence, on_frame);
    if (!st.ok()) {
      reset();
      return st;
    }
  }
  reset();
  return Status::Ok();
}

Status Animator::on_mel(std::span<const float> mel, const FrameCallback& on_frame) {
  State& s = *state_;
  const ModelMeta& meta = model_->meta();
  const Model::Impl& impl = model_->impl();
  const int64_t j = next_mel_++;
  const bool frame_due = j == meta.mel_of_frame(next_frame_) + meta.lookahead_frames;
  int64_t t0 = monotonic_now_ns();
  torch::Tensor audio_code;
  if (s.audio_native) {
    s.audio_native->step(mel, s.audio_state,
                         frame_due ? std::span<float>(s.audio_code) : std::span<float>());
    // A tensor over the code only when a frame reads it (1 mel frame in 3).
    if (frame_due)
      audio_code = float_view(s.audio_code, {static_cast<int64_t>(s.audio_code.size())});
  } else {
    auto pushed =
        impl.call(impl.audio_push, "audio_push", {float_view(mel, {meta.mel.n_mels}), s.audio});
    if (!pushed) return pushed.error();
    const auto& out = pushed->toTupleRef().elements();
    s.audio = out[1].toTensor();
    audio_code = out[0].toTensor();
  }
  int64_t t1 = monotonic_now_ns();
  timings_.audio_ns += t1 - t0;
  ++timings_.mel_frames;
  if (!frame_due) return Status::Ok();

  const int64_t t = next_frame_;
  torch::Tensor mesh;
  if (meta.kind == ModelKind::kMeshTalk) {
    if (options_.argmax)
      std::fill(s.gumbel.begin(), s.gumbel.end(), 0.0f);
    else
      gumbel_frame(options_.seed, t, meta.heads, meta.classes, s.gumbel);
    torch::Tensor codes;
    if (s.heads) {
      MT_RETURN_IF_ERROR(native_context_step(impl, *s.heads, *s.scratch, audio_code, s.context,
                                             s.gumbel, s.codes));
      codes = long_view(s.codes, {meta.heads});
    } else {
      auto step =
          impl.call(impl.context_step, "context_step",
                    {audio_code, float_view(s.gumbel, {meta.heads, meta.classes}), s.context});
      if (!step) return step.error();
      const auto& st = step->toTupleRef().elements();
      codes = st[0].toTensor();
      s.context = st[2].toTensor();
    }
    t0 = monotonic_now_ns();
    timings_.context_ns += t0 - t1;
    if (!s.heads) s.codes = to_vector<int64_t>(codes);
    if (s.decoder_native) {
      s.positions.resize(static_cast<size_t>(meta.vertex_count) * 3);
      s.decoder_native->step(s.codes, s.positions);
    } else {
      auto dec = impl.call(impl.decode_step, "decode_step", {codes, s.template_code, s.decoder});
      if (!dec) return dec.error();
      const auto& d = dec->toTupleRef().elements();
      mesh = d[0].toTensor();
      s.decoder = d[1].toTensor();
    }
  } else {
    t0 = t1;
    auto dec = impl.call(impl.decode_step, "decode_step", {audio_code, s.template_code, s.decoder});
    if (!dec) return dec.error();
    const auto& d = dec->toTupleRef().elements();
    mesh = d[0].toTensor();
    s.decoder = d[1].toTensor();
    s.codes.clear();
  }
  if (mesh.defined()) {
    torch::Tensor m = mesh.contiguous();
    const float* p = m.data_ptr<float>();
    s.positions.assign(p, p + m.numel());
  }
  timings_.decode_ns += monotonic_now_ns() - t0;
  ++timings_.frames;
  ++next_frame_;
  AnimatedFrame f;
  f.index = t;
  f.capture_ns = capture_ns_of(t * meta.sample_rate / meta.fps);
  f.positions = s.positions;
  f.codes = s.codes;
  on_frame(f);
  return Status::Ok();
}

}  // namespace mt::inference
