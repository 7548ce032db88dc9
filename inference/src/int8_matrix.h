// Int8 weight matrices and their matrix-vector products (no libtorch), shared by the native
// context step (context_heads.h) and the native decoder step (native_decoder.h). See
// docs/runtime.md, "Native steps".
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <vector>

#include "mt/inference/int8_kernel.h"

namespace mt::inference {

// A float vector quantized to uint8 with a scale and zero point (x ≈ scale · (u - zero)), the
// asymmetric scheme of PyTorch's dynamic quantization: the range [min(x, 0), max(x, 0)] in
// 255 steps.
struct QuantizedVector {
  std::vector<uint8_t> u;
  float scale = 1.0f;
  int zero = 0;

  void quantize(std::span<const float> x);
};

// An int8 matrix with one scale per row and a float bias: y = bias + scale ⊙ (Q x).
struct Int8Matrix {
  int rows = 0, cols = 0;
  int ld = 0;                 // row r starts at q + r·ld (cols, or more for a columns() view)
  const int8_t* q = nullptr;  // rows × cols, in `storage`
  // What holds q: a vector of its own (quantize), or the model file's weight tensor, so that
  // the runtime reads the module's int8 weights in place instead of a copy (from_qint8).
  std::shared_ptr<const void> storage;
  std::vector<float> scale;   // rows
  std::vector<float> bias;    // rows (zeros when the layer has none)
  std::vector<int32_t> sums;  // rows: Σ of each row of q (apply_quantized's zero point term)

  // Symmetric per-row quantization of rows × cols of w (rows `stride` apart): scale max|w|/127.
  static Int8Matrix quantize(const float* w, int stride, int rows, int cols, const float* bias);
  // The same for rows computed one at a time (row_of(r, out[cols])), with no float copy of
  // the whole matrix; zero bias.
  static Int8Matrix quantize_rows(int rows, int cols,
                                  const std::function<void(int, float*)>& row_of);
  // An already quantized qint8 matrix (zero point 0) with one scale for every row: q is read
  // in place and `owner` keeps it alive; without an owner, q is copied.
  static Int8Matrix from_qint8(const int8_t* q, float scale, int rows, int cols, const float* bias,
                               std::shared_ptr<const void> owner = nullptr);

  // Columns [first, first + count) as a matrix of their own, sharing the storage; the bias only
  // when with_bias (else zeros), so that the parts of one layer add up to it once.
  Int8Matrix columns(int first, int count, bool with_bias) const;

  // y[r] = (bias + scale ⊙ (Q x))[r] · mul[r] + add[r], x quantized (x.u has cols values): an
  // integer dot product per row on the kernel int8_kernel() names (mt/inference/int8_kernel.h). mul and add may be empty
  // (1 and 0).
  void apply_quantized(const QuantizedVector& x, float* y, std::span<const float> mul = {},
                       std::span<const float> add = {}) const;
};


}  // namespace mt::inference
