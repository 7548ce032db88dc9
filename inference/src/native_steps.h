// The per-frame steps (steps.h) on the native kernels, with no libtorch: what a device model
// file runs (native_backend.cpp) and what a TorchScript file runs where load() chose the
// native implementation (torch_steps.cpp). One implementation of each.
#pragma once

#include <memory>
#include <string>

#include "context_heads.h"
#include "mt/inference/model.h"
#include "native_audio.h"
#include "native_decoder.h"
#include "steps.h"

namespace mt::inference {

// The audio step, its state after an unbounded run of silence (the meta's log floor).
std::unique_ptr<AudioStep> native_audio_step(std::shared_ptr<const AudioWeights> w,
                                             const ModelMeta& meta);
// The context step of int8 weights (native_bases()): all of it native; its history of each
// layer's inputs starts at zeros, as TorchScript's context_initial_state.
std::unique_ptr<ContextStep> native_context_step(std::shared_ptr<const ContextWeights> w);
// The decoder step with the native template encoder; errors name `path`.
std::unique_ptr<DecoderStep> native_decoder_step(const std::string& path,
                                                 std::shared_ptr<const DecoderWeights> w);

}  // namespace mt::inference
