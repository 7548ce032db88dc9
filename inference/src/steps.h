// The three per-frame steps of a model: the audio encoder (one mel frame), the context model
// (one visual frame's codes) and the decoder (one visual frame's mesh). Each step object holds
// one stream's state; Model::load chose, once, whether each runs TorchScript's method or the
// native code (docs/runtime.md, "Native steps"), and Model::new_*_step() make them. The
// Animator, Model::sample and Model::decode are loops over these steps and nothing else, so
// the streaming and the whole-sequence paths run the same code.
//
// No libtorch here: the Animator includes this header and holds no libtorch types.
// Threads: a step object is used by one thread; the Model it came from may be shared.
#pragma once

#include <cstdint>
#include <span>

#include "mt/core/error.h"

namespace mt::inference {

class AudioStep {
 public:
  virtual ~AudioStep() = default;
  // The state after an unbounded run of silence (the start of an utterance).
  virtual void reset() = 0;
  // One log-mel frame [n_mels]. Writes the audio code of the window ending at this frame
  // into code [A] unless code is empty (the caller asks only on frames that read it).
  virtual Status step(std::span<const float> mel, std::span<float> code) = 0;
};

class ContextStep {
 public:
  virtual ~ContextStep() = default;
  // No frames before (the start of an utterance).
  virtual void reset() = 0;
  // One visual frame: its audio code [A] and Gumbel noise [H×C] (zeros: argmax) -> codes [H].
  virtual Status step(std::span<const float> audio_code, std::span<const float> gumbel,
                      std::span<int64_t> codes) = 0;
};

class DecoderStep {
 public:
  virtual ~DecoderStep() = default;
  // The face (V×3 mm, already checked for size and finiteness), from the next frame on.
  virtual Status set_template(std::span<const float> positions) = 0;
  // No frames before (the start of an utterance); the template is kept.
  virtual void reset() = 0;
  // One visual frame -> mesh [V×3] mm. MeshTalk reads the codes [H], the regression
  // baseline the audio code [A]; each ignores the other.
  virtual Status step(std::span<const int64_t> codes, std::span<const float> audio_code,
                      std::span<float> mesh) = 0;
};

}  // namespace mt::inference
