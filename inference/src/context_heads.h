// The context model's step, natively (no libtorch): what ContextModel.step() in
// training/networks.py does, on weights read from the exported module at load. The TorchScript
// loop spends ~10 interpreted operations per (head, layer) on tiny matrix-vector products;
// here they are plain loops. See docs/runtime.md, "The native context step".
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "int8_matrix.h"

namespace mt::inference {

// Everything the native step reads, built once at load (native_weights.h from a device model
// file, or torch_weights.cpp from a TorchScript file) and shared by the Animators of a model.
struct ContextWeights {
  int layers = 0, heads = 0, hidden = 0, classes = 0, audio = 0;
  float slope = 0.0f;  // leaky ReLU slope

  // The head loop, float files: views of the pack_step() attributes (owned by the model).
  const float* cur_w = nullptr;  // [layers, H, D, H*D]: head h uses columns < (h+1)*D
  const float* cur_b = nullptr;  // [layers, H, D]
  const float* out_w = nullptr;  // [H, C, D]
  const float* out_b = nullptr;  // [H, C]
  // The head loop, int8 files: the file's own qint8 per-head Linears (cur_q[layer * H + h] is
  // D × (h+1)*D, out_q[h] C × D).
  std::vector<Int8Matrix> cur_q, out_q;
  const float* embedding = nullptr;  // [H*C, D]: head h's class c is row h*C + c (float)
  std::shared_ptr<const void> keep;  // what the float pointers point into, when not the module

  // The codes-independent part (context_bases), int8 files only: each layer's dilated past
  // tap (input: its own input at t - d, then the code embeddings at t - d; the first layer
  // only the embeddings) and audio term, and the output layer's audio term. Empty: TorchScript
  // computes it (float files, whose float matrix-vector products libtorch does as fast).
  struct Tap {
    int dilation = 1;
    bool first = false;
    Int8Matrix past, audio;  // past: H*D × (first ? 1 : 2)·H*D; audio: H*D × A
    // With embedding tables (use_tables): the past tap split into its part on the layer's own
    // input at t - d (past_x, with the bias; none for the first layer) and its part on the
    // code embeddings at t - d, precomputed for every head and class (embedding_table): that
    // part of a frame is then H table rows, not an H·D × H·D product.
    Int8Matrix past_x, table;
  };
  std::vector<Tap> taps;
  bool use_tables = false;
  Int8Matrix out_audio;  // H*C × A
  int history = 0;       // frames of history per layer in the state (the largest dilation)

  bool int8() const { return !cur_q.empty(); }
  bool native_bases() const { return !taps.empty(); }
};

// Appends a frame's layer inputs `now` [layers, row] to `history` [layers, frames, row]
// (oldest frame first), dropping each layer's oldest frame: the context step's state.
void push_history(std::vector<float>& history, std::span<const float> now, int layers, size_t row);

// Decides use_tables (at most 32 MB of tables) and builds past_x and the tables of every tap
// when so: what the int8 weights derive at load, from whichever file they came.
void prepare_tables(ContextWeights& w);

// The table of a past tap's part on the code embeddings: row h·C + c is
// past[:, first_col + h·D, + D) · embedding[h·C + c] (H·C × rows, int8 per row).
Int8Matrix embedding_table(const Int8Matrix& past, int first_col, const float* embedding,
                           int heads, int classes, int hidden);

class ContextHeads {
 public:
  explicit ContextHeads(std::shared_ptr<const ContextWeights> w);

  // A new sequence: the codes of the frames before are unknown (their embeddings zero, as the
  // zero history holds). The caller resets the history it passes to bases() with it.
  void reset();

  // The codes-independent part of a frame (native_bases() only): from the audio code [A] and
  // the history [layers, history, H*D] (oldest frame first), bases [layers, H, D] and
  // oa [H, C].
  void bases(std::span<const float> audio, std::span<const float> history, std::span<float> bases,
             std::span<float> oa);

  // One frame: bases [layers, H, D] and oa [H, C], gumbel [H, C] (zeros: argmax). Writes
  // codes [H] (code_h = first argmax of logits_h + gumbel_h), logits [H, C] and this frame's
  // input of every layer, now [layers, H*D] (layer 0: the code embeddings), which the caller
  // appends to the history. Not thread-safe (a workspace inside).
  void step(std::span<const float> bases, std::span<const float> oa, std::span<const float> gumbel,
            std::span<int64_t> codes, std::span<float> logits, std::span<float> now);

  const ContextWeights& weights() const { return *w_; }

 private:
  std::shared_ptr<const ContextWeights> w_;
  std::vector<int64_t> past_codes_;  // [history, H], oldest first; -1: none (use_tables)
  std::vector<float> e_;    // [(H+1), D]: row 0 zero ("head -1"), row h+1 head h's embedding
  std::vector<float> xs_;   // [layers + 1, H, D]: xs[l] is layer l's input, xs[l+1] its output
  std::vector<float> pin_;  // [2·H*D]: a past tap's input
  std::vector<float> tmp_;  // [H*D]
  QuantizedVector qpin_, qaudio_;  // bases(): the past tap's and the audio code's inputs
};

}  // namespace mt::inference
