// The streaming Animator: the streaming mel and the three per-frame steps (steps.h), no
// libtorch. Contract: include/mt/inference/animator.h.
#include "mt/inference/animator.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "mt/core/clock.h"
#include "mt/inference/gumbel.h"
#include "steps.h"

namespace mt::inference {

struct Animator::State {
  explicit State(StreamingMel m) : mel(std::move(m)) {}
  StreamingMel mel;
  std::unique_ptr<AudioStep> audio;
  std::unique_ptr<ContextStep> context;  // null for the regression baseline
  std::unique_ptr<DecoderStep> decoder;
  std::vector<float> silence;     // n_mels × ln(log_offset)
  std::vector<float> audio_code;  // A of the frame due
  std::vector<float> gumbel;      // H×C
  std::vector<int64_t> codes;     // H of the last frame (empty for the baseline)
  std::vector<float> positions;   // V×3 of the last frame
};

namespace {

constexpr int kWarmupFrames = 4;  // TorchScript's profiling executor optimises after a few runs
constexpr size_t kSummaryPiece = 1024;  // samples summarised before the mel takes them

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
  const Model& m = *a->model_;
  s.silence.assign(static_cast<size_t>(meta.mel.n_mels),
                   static_cast<float>(std::log(meta.mel.log_offset)));
  s.audio_code.assign(static_cast<size_t>(meta.code_size), 0.0f);
  s.positions.assign(static_cast<size_t>(meta.vertex_count) * 3, 0.0f);
  auto audio = m.new_audio_step();
  if (!audio) return audio.error();
  s.audio = std::move(*audio);
  if (meta.kind == ModelKind::kMeshTalk) {
    auto context = m.new_context_step();
    if (!context) return context.error();
    s.context = std::move(*context);
    s.gumbel.assign(static_cast<size_t>(meta.heads) * static_cast<size_t>(meta.classes), 0.0f);
    s.codes.assign(static_cast<size_t>(meta.heads), 0);
  }
  auto decoder = m.new_decoder_step();
  if (!decoder) return decoder.error();
  s.decoder = std::move(*decoder);
  // Frames in flight: those whose samples are in but which wait for their look-ahead, plus
  // those one piece of a block reaches.
  a->summaries_.resize(static_cast<size_t>(
      (a->latency_samples() + static_cast<int64_t>(kSummaryPiece)) * meta.fps / meta.sample_rate +
      4));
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
  MT_RETURN_IF_ERROR(state_->decoder->set_template(positions));
  return Status::Ok();
}

void Animator::reset() {
  State& s = *state_;
  s.mel.reset();
  s.audio->reset();
  if (s.context) s.context->reset();
  s.decoder->reset();
  next_frame_ = 0;
  next_mel_ = 0;
  block_count_ = 0;
  std::fill(summaries_.begin(), summaries_.end(), Summary{});
  gaps_.clear();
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

Status Animator::push(std::span<const float> samples, int64_t capture_ns, SampleTag tag,
                      const FrameCallback& on_frame) {
  for (size_t i = 0; i < samples.size(); ++i)
    if (!std::isfinite(samples[i]))
      return Error(Errc::kInvalidArgument,
                        "audio sample " + std::to_string(i) + " of the block is not finite");
  if (samples.empty()) return Status::Ok();
  const int64_t first = state_->mel.samples_pushed();
  blocks_[static_cast<size_t>(block_count_ % kBlocks)] = {first, capture_ns};
  ++block_count_;
  // Before any frame of the block comes out: the frames before it look ahead into it.
  if (tag == SampleTag::kGap) {
    const int64_t end = first + static_cast<int64_t>(samples.size());
    if (!gaps_.empty() && gaps_.back()[1] == first)
      gaps_.back()[1] = end;
    else
      gaps_.push_back({first, end});
  }
  Status failed;
  int64_t inner_ns = 0;  // spent in on_mel, so not mel
  const int64_t start = monotonic_now_ns();
  // In pieces, so that the summaries hold every frame in flight (create() sized them).
  for (size_t off = 0; off < samples.size(); off += kSummaryPiece) {
    const auto piece = samples.subspan(off, std::min(kSummaryPiece, samples.size() - off));
    summarise(piece, first + static_cast<int64_t>(off), tag);
    state_->mel.push(piece, [&](int64_t, std::span<const float> mel) {
      const int64_t t0 = monotonic_now_ns();
      if (failed.ok()) failed = on_mel(mel, on_frame);
      inner_ns += monotonic_now_ns() - t0;
    });
  }
  timings_.mel_ns += monotonic_now_ns() - start - inner_ns;
  if (!failed.ok()) {
    reset();
    return failed;
  }
  return Status::Ok();
}

void Animator::summarise(std::span<const float> samples, int64_t first, SampleTag tag) {
  const ModelMeta& m = model_->meta();
  const int64_t rate = m.sample_rate, fps = m.fps;
  const int64_t end = first + static_cast<int64_t>(samples.size());
  for (int64_t s = first; s < end;) {
    const int64_t k = s * fps / rate;
    // The first sample of frame k + 1: ⌈(k + 1)·rate / fps⌉.
    const int64_t stop = std::min(end, ((k + 1) * rate + fps - 1) / fps);
    Summary& b = summaries_[static_cast<size_t>(k) % summaries_.size()];
    if (b.frame != k) b = Summary{k};
    for (int64_t i = s; i < stop; ++i) {
      const double x = samples[static_cast<size_t>(i - first)];
      b.sum_sq += x * x;
    }
    const auto n = static_cast<uint32_t>(stop - s);
    b.n += n;
    if (tag == SampleTag::kMuted) b.muted += n;
    if (tag == SampleTag::kGap) b.gap += n;
    s = stop;
  }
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
  const int64_t j = next_mel_++;
  const bool frame_due = j == meta.mel_of_frame(next_frame_) + meta.lookahead_frames;
  const int64_t t0 = monotonic_now_ns();
  // The code only when a frame reads it (1 mel frame in 3).
  MT_RETURN_IF_ERROR(
      s.audio->step(mel, frame_due ? std::span<float>(s.audio_code) : std::span<float>()));
  const int64_t t1 = monotonic_now_ns();
  timings_.audio_ns += t1 - t0;
  ++timings_.mel_frames;
  if (!frame_due) return Status::Ok();

  const int64_t t = next_frame_;
  if (s.context) {
    if (options_.argmax)
      std::fill(s.gumbel.begin(), s.gumbel.end(), 0.0f);
    else
      gumbel_frame(options_.seed, t, meta.heads, meta.classes, s.gumbel);
    MT_RETURN_IF_ERROR(s.context->step(s.audio_code, s.gumbel, s.codes));
  }
  const int64_t t2 = monotonic_now_ns();
  timings_.context_ns += t2 - t1;
  MT_RETURN_IF_ERROR(s.decoder->step(s.codes, s.audio_code, s.positions));
  timings_.decode_ns += monotonic_now_ns() - t2;
  ++timings_.frames;
  ++next_frame_;
  AnimatedFrame f;
  f.index = t;
  const int64_t centre = t * meta.sample_rate / meta.fps;
  f.capture_ns = capture_ns_of(centre);
  if (const Summary& b = summaries_[static_cast<size_t>(t) % summaries_.size()];
      b.frame == t && b.n > 0) {
    f.samples = b.n;
    f.muted_samples = b.muted;
    f.gap_samples = b.gap;
    f.rms = std::sqrt(b.sum_sq / b.n);
  }
  const int64_t ahead = latency_samples();
  while (!gaps_.empty() && gaps_.front()[1] <= centre) gaps_.pop_front();
  f.gap_ahead = !gaps_.empty() && gaps_.front()[0] < centre + ahead;
  f.at_start = centre < ahead;
  f.positions = s.positions;
  f.codes = s.codes;
  on_frame(f);
  return Status::Ok();
}

}  // namespace mt::inference
