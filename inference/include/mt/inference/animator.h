// Streaming MeshTalk: 16 kHz mono audio in, one face mesh per 1/30 s out (DESIGN.md "Data
// flow", MESHTALK.md "Streaming").
//
// Per new 10 ms of audio: one log-mel frame (StreamingMel) → the audio step (cached convolution
// state). When mel frame j(t) + lookahead has been pushed, visual frame t is complete: the
// context step samples its H categorical heads, head by head, from the cached state of the
// previous frames (Gumbel-max with the counter-based noise of gumbel.h, or argmax), and the
// decoder step turns the codes into a mesh with the cached template encoding and the
// decoder's LSTM state. The steps are the Model's (Model::new_*_step: TorchScript or native,
// chosen at load); the Animator holds no libtorch type. Nothing is ever recomputed; all state has a
// fixed size, so memory does not grow with the length of the audio.
//
// Timing: frame t shows the audio around sample t·16000/30 and is emitted once the samples
// up to 160·(j(t) + lookahead) + 400 have been pushed: 125 ms later with the default 100 ms
// look-ahead. Its capture_ns is the capture time of sample ⌊t·16000/30⌋, interpolated
// from the capture_ns given with the block that held it.
//
// Streaming equals the whole-sequence path (Model::audio_codes → sample → decode, the latter
// two loops over the same steps) for the same seed: push(all samples) + finish() emits exactly
// meta.frames_for_samples(N) frames. (Float models agree to float rounding; int8 ones within the
// quantization error, since dynamic quantization scales activations per call.)
//
// Frame summaries: the Animator alone maps samples to frames. Each block is pushed with a
// tag (real audio, silence standing for muted audio, silence standing for a gap: lost or
// missing audio), and each frame comes out with the summary of its own samples, those whose
// frame ⌊s·fps/rate⌋ is t: how many, their loudness, how many were muted or gap, and whether
// the audio it looked ahead at, [centre, centre + latency_samples()), held a gap. The daemon
// builds its frame flags from these alone (daemon.h, "Frame flags").
//
// Threads: not thread-safe; one inference thread owns an Animator. The Model may be shared.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <span>
#include <vector>

#include "mt/core/error.h"
#include "mt/inference/model.h"

namespace mt::inference {

struct AnimatorOptions {
  uint64_t seed = 1;    // Gumbel noise seed (gumbel.h)
  bool argmax = false;  // most likely code per head instead of sampling
};

// Where pushed samples came from.
enum class SampleTag : uint8_t {
  kReal,   // captured audio
  kMuted,  // silence in place of muted audio
  kGap,    // silence in place of audio that was lost or never came
};

struct AnimatedFrame {
  int64_t index = 0;       // visual frame within the utterance, from 0
  int64_t capture_ns = 0;  // see "Timing"
  // The frame's own samples (see "Frame summaries"): every frame emitted had all of them
  // pushed, finish()'s too (533 or 534 at 16 kHz and 30 fps).
  uint32_t samples = 0;
  uint32_t muted_samples = 0, gap_samples = 0;  // of them, tagged kMuted / kGap
  double rms = 0.0;                             // their loudness (RMS)
  bool gap_ahead = false;            // a kGap sample in [centre, centre + latency_samples())
  bool at_start = false;             // centre < latency_samples(): the utterance's first frames
  std::span<const float> positions;  // V×3 mm, valid during the callback only
  std::span<const int64_t> codes;    // H (empty for the regression baseline)
};

using FrameCallback = std::function<void(const AnimatedFrame&)>;

// Where the compute time goes (CLOCK_MONOTONIC ns, cumulative since create() or
// clear_timings()); the callback's own time is not counted.
struct AnimatorTimings {
  int64_t mel_ns = 0;      // log-mel front end
  int64_t audio_ns = 0;    // audio_push, every mel frame
  int64_t context_ns = 0;  // context_step (with the Gumbel noise), every visual frame
  int64_t decode_ns = 0;   // decode_step, every visual frame
  int64_t mel_frames = 0;
  int64_t frames = 0;
};

class Animator {
 public:
  // template_positions: V×3 mm (checked against the model's vertex count; check the
  // triangles with Model::check_template). Encodes the template once.
  static Expected<std::unique_ptr<Animator>> create(std::shared_ptr<const Model> model,
                                                    std::span<const float> template_positions,
                                                    const AnimatorOptions& options = {});
  ~Animator();
  Animator(const Animator&) = delete;
  Animator& operator=(const Animator&) = delete;

  // Appends 16 kHz mono samples of kind `tag` whose first one was captured at capture_ns
  // (CLOCK_MONOTONIC; 0 if unknown) and calls on_frame for every frame they complete, in
  // order. Any block size, including 0. Errors: kInvalidArgument (a NaN or infinite
  // sample, naming its index; nothing of the block is used), kInternal (libtorch failed,
  // the message names the method; the utterance is reset).
  Status push(std::span<const float> samples, int64_t capture_ns, SampleTag tag,
              const FrameCallback& on_frame);
  // Real audio.
  Status push(std::span<const float> samples, int64_t capture_ns, const FrameCallback& on_frame) {
    return push(samples, capture_ns, SampleTag::kReal, on_frame);
  }

  // End of the utterance: emits the frames still owed for the samples pushed so far (mel
  // frames past the end are silence, as in training), then reset().
  Status finish(const FrameCallback& on_frame);

  // Starts a new utterance: history cleared as after endless silence, frame index back to
  // 0. The template encoding is kept.
  void reset();

  // Replaces the face; takes effect from the next frame. kInvalidArgument on a wrong size.
  Status set_template(std::span<const float> template_positions);

  const Model& model() const { return *model_; }
  const AnimatorOptions& options() const { return options_; }
  void set_options(const AnimatorOptions& options) { options_ = options; }
  int64_t samples_pushed() const;
  int64_t frames_emitted() const { return next_frame_; }
  const AnimatorTimings& timings() const { return timings_; }
  void clear_timings() { timings_ = {}; }
  // Samples between a frame's centre and the last sample it needs.
  int64_t latency_samples() const;

  struct State;  // the mel and the steps (inference/src/steps.h)

 private:
  Animator() = default;
  Status on_mel(std::span<const float> mel, const FrameCallback& on_frame);
  // Adds samples (the first at utterance position `first`) to their frames' summaries.
  void summarise(std::span<const float> samples, int64_t first, SampleTag tag);
  int64_t capture_ns_of(int64_t sample) const;

  std::shared_ptr<const Model> model_;
  AnimatorOptions options_;
  std::unique_ptr<State> state_;
  int64_t next_frame_ = 0;
  int64_t next_mel_ = 0;  // mel frames pushed into the audio encoder
  // (first sample index, capture_ns) of the last kBlocks blocks, for capture_ns_of().
  static constexpr int kBlocks = 64;
  struct BlockTime {
    int64_t sample = 0;
    int64_t ns = 0;
  };
  std::array<BlockTime, kBlocks> blocks_{};
  AnimatorTimings timings_;
  int64_t block_count_ = 0;
  // Summaries of the frames whose samples are in but which are not out yet, by index modulo
  // the size; and the kGap ranges [from, to) of samples not yet behind every frame's centre.
  struct Summary {
    int64_t frame = -1;
    double sum_sq = 0.0;
    uint32_t n = 0, muted = 0, gap = 0;
  };
  std::vector<Summary> summaries_;
  std::deque<std::array<int64_t, 2>> gaps_;
};

}  // namespace mt::inference
