// The head-by-head part of the context model's step, natively (no libtorch): what
// ContextModel.step() in training/model.py does after step_bases(), on the weights that
// pack_step() stacks at export. The TorchScript loop spends ~10 interpreted operations per
// (head, layer) on tiny matrix-vector products; here they are plain loops.
#pragma once

#include <cstdint>
#include <span>
#include <vector>

namespace mt::inference {

// Views of the exported attributes (float32, contiguous; owned by the model).
struct ContextHeadWeights {
  int layers = 0, heads = 0, hidden = 0, classes = 0;
  float slope = 0.0f;                // leaky ReLU slope
  const float* cur_w = nullptr;      // [layers, H, D, H*D]: head h uses columns < (h+1)*D
  const float* cur_b = nullptr;      // [layers, H, D]
  const float* out_w = nullptr;      // [H, C, D]
  const float* out_b = nullptr;      // [H, C]
  const float* embedding = nullptr;  // [H*C, D]: head h's class c is row h*C + c
};

class ContextHeads {
 public:
  explicit ContextHeads(const ContextHeadWeights& w);

  // One frame: bases [layers, H, D] and oa [H, C] from context_bases, gumbel [H, C] (zeros:
  // argmax). Writes codes [H] (code_h = first argmax of logits_h + gumbel_h), logits [H, C]
  // and this frame's input of every layer, now [layers, H*D] (layer 0: the code embeddings),
  // which the caller appends to the history. Not thread-safe (a workspace inside).
  void step(std::span<const float> bases, std::span<const float> oa, std::span<const float> gumbel,
            std::span<int64_t> codes, std::span<float> logits, std::span<float> now);

  const ContextHeadWeights& weights() const { return w_; }

 private:
  ContextHeadWeights w_;
  std::vector<float> e_;   // [(H+1), D]: row 0 zero ("head -1"), row h+1 head h's embedding
  std::vector<float> xs_;  // [layers + 1, H, D]: xs[l] is layer l's input, xs[l+1] its output
};

}  // namespace mt::inference
