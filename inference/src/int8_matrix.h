// Int8 weight matrices and their matrix-vector products (no libtorch), shared by the native
// context step (context_heads.h) and the native decoder step (native_decoder.h). See
// docs/runtime.md, "Native steps".
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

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
  std::vector<int8_t> q;       // rows × cols
  std::vector<float> scale;    // rows
  std::vector<float> bias;     // rows (zeros when the layer has none)
  std::vector<int32_t> sums;   // rows: Σ of each row of q (apply_quantized's zero point term)

  // Symmetric per-row quantization of rows × cols of w (rows `stride` apart): scale max|w|/127.
  static Int8Matrix quantize(const float* w, int stride, int rows, int cols, const float* bias);
  // An already quantized qint8 matrix (zero point 0) with one scale for every row.
  static Int8Matrix from_qint8(const int8_t* q, float scale, int rows, int cols, const float* bias);

  // y[r] = (bias + scale ⊙ (Q x))[r] · mul[r] + add[r], x quantized (x.u has cols values): an
  // integer dot product per row (AVX-512 VNNI where the CPU has it: 64 multiply-adds per
  // instruction). mul and add may be empty (1 and 0).
  void apply_quantized(const QuantizedVector& x, float* y, std::span<const float> mul = {},
                       std::span<const float> add = {}) const;
};

// Whether apply_quantized uses the CPU's 8-bit dot-product instructions (for reports).
bool int8_dot_instructions();
// Turns them off (the portable loop) or back on where the CPU has them, for the tests that
// compare both; returns int8_dot_instructions(). Process-wide.
bool use_int8_dot_instructions(bool on);

}  // namespace mt::inference
