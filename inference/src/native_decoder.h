// The MeshTalk decoder's step, natively (no libtorch): what MeshTalk.decode_step() in
// training/model.py does for an int8 file, on the file's own qint8 weights read at load.
// TorchScript spends ~1 ms of interpreted operations (one-hot, concatenations, splits,
// reshapes) around a dynamically quantized 512 -> V*3 layer that oneDNN does in ~0.9 ms for
// one row; here the layer is one integer matrix-vector product (~0.2 ms with AVX-512 VNNI)
// fused with the mesh's denormalisation. See docs/runtime.md, "Native steps".
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "int8_matrix.h"

namespace mt::inference {

// Everything the native step reads, built once at load (native_weights.h from a device model
// file, or torch_weights.cpp from a TorchScript file) and shared by the Animators of a model.
// Sizes as in Decoder (training/networks.py): the template code is
// [V*3 + sum(hidden)] = the normalised template, then each encoder activation.
struct DecoderWeights {
  int heads = 0, classes = 0, v3 = 0;
  float slope = 0.0f;             // leaky ReLU slope
  std::vector<int> sizes;         // the template code's parts: V*3, then the encoder's widths
  Int8Matrix bottleneck;          // n × (H*C + n): [one-hot codes, the last skip] -> n
  struct Lstm {
    Int8Matrix ih, hh;            // 4n × in and 4n × n, gates i, f, g, o; ih.bias = b_ih + b_hh
  };
  std::vector<Lstm> lstm;
  bool lstm_residual = true;
  std::vector<Int8Matrix> up;     // n -> ... -> V*3; the last one with quantized activations
  std::vector<Int8Matrix> enc;    // the template encoder: V*3 -> sizes[1] -> ... -> n
  // The mesh: template + (up(x) + bias) ⊙ expr_std + expr_mean, the template being
  // the template code's first part denormalised (⊙ vertex_std + vertex_mean); all V*3.
  std::vector<float> bias, expr_mean, expr_std, vertex_mean, vertex_std;

  int lstm_size() const { return lstm.empty() ? 0 : lstm.front().hh.cols; }
  size_t template_code_size() const;
  // A template (V×3 mm) -> its code [template_code_size()]: the normalised template, then each
  // encoder layer's output (TorchScript's encode_template, with the layers' inputs quantized to
  // 8 bits as the file's dynamically quantized Linears do).
  std::vector<float> encode_template(std::span<const float> positions) const;
};

class NativeDecoder {
 public:
  explicit NativeDecoder(std::shared_ptr<const DecoderWeights> w);

  // The template's part of every frame, from its code (DecoderWeights::encode_template).
  // Fails (false) when the code has another size than the weights' layout.
  bool set_template(std::span<const float> template_code);
  // Zero LSTM state: a new utterance.
  void reset();
  // One frame: codes [H] (each < C) -> mesh [V*3] in mm; carries the LSTM state.
  void step(std::span<const int64_t> codes, std::span<float> mesh);

  const DecoderWeights& weights() const { return *w_; }

 private:
  std::shared_ptr<const DecoderWeights> w_;
  std::vector<float> skips_;      // the template code
  std::vector<float> top_;        // bottleneck bias + its last-skip columns · the last skip
  std::vector<float> mesh_add_;   // per template: template + (last bias + bias) ⊙ std + mean
  std::vector<float> h_, c_;      // [layers, n]
  std::vector<float> x_, y_, gates_;
  QuantizedVector xq_;
};

}  // namespace mt::inference
