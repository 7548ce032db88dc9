#include "native_decoder.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace mt::inference {
namespace {

float sigmoid(float x) { return 1.0f / (1.0f + std::exp(-x)); }

}  // namespace

size_t DecoderWeights::template_code_size() const {
  return static_cast<size_t>(std::accumulate(sizes.begin(), sizes.end(), 0));
}

std::vector<float> DecoderWeights::encode_template(std::span<const float> positions) const {
  std::vector<float> code(static_cast<size_t>(v3));
  for (size_t i = 0; i < code.size(); ++i)
    code[i] = (positions[i] - vertex_mean[i]) / vertex_std[i];
  code.reserve(template_code_size());
  std::vector<float> x(code), y;
  QuantizedVector q;
  for (const Int8Matrix& m : enc) {
    q.quantize(x);
    y.resize(static_cast<size_t>(m.rows));
    m.apply_quantized(q, y.data());
    for (float& v : y) v = v > 0.0f ? v : v * slope;
    code.insert(code.end(), y.begin(), y.end());
    x.swap(y);
  }
  return code;
}

NativeDecoder::NativeDecoder(std::shared_ptr<const DecoderWeights> w) : w_(std::move(w)) {
  const DecoderWeights& d = *w_;
  const size_t n = static_cast<size_t>(d.lstm_size());
  h_.assign(d.lstm.size() * n, 0.0f);
  c_.assign(d.lstm.size() * n, 0.0f);
  size_t widest = static_cast<size_t>(d.bottleneck.rows);
  for (const Int8Matrix& m : d.up) widest = std::max(widest, static_cast<size_t>(m.rows));
  x_.resize(widest);
  y_.resize(std::max(widest, 4 * n));  // an up layer's output or the LSTM's recurrent gates
  gates_.resize(4 * n);
}

bool NativeDecoder::set_template(std::span<const float> code) {
  const DecoderWeights& d = *w_;
  if (code.size() != d.template_code_size()) return false;
  skips_.assign(code.begin(), code.end());
  // The bottleneck's template part: its bias and the columns after the one-hot codes times
  // the last skip (the template code's last part).
  const size_t hc = static_cast<size_t>(d.heads) * d.classes;
  const size_t n = static_cast<size_t>(d.bottleneck.rows);
  const float* last = skips_.data() + skips_.size() - n;
  top_.resize(n);
  for (size_t r = 0; r < n; ++r) {
    const int8_t* row = d.bottleneck.q + r * d.bottleneck.cols + hc;
    float s = 0.0f;
    for (size_t i = 0; i < n; ++i) s += static_cast<float>(row[i]) * last[i];
    top_[r] = d.bottleneck.bias[r] + d.bottleneck.scale[r] * s;
  }
  // The mesh's part that does not change: the template (the code's first part, denormalised)
  // + bias ⊙ expr_std + expr_mean; the last layer's bias is in the layer.
  mesh_add_.resize(static_cast<size_t>(d.v3));
  for (size_t i = 0; i < mesh_add_.size(); ++i)
    mesh_add_[i] = skips_[i] * d.vertex_std[i] + d.vertex_mean[i] + d.bias[i] * d.expr_std[i] +
                   d.expr_mean[i];
  return true;
}

void NativeDecoder::reset() {
  std::fill(h_.begin(), h_.end(), 0.0f);
  std::fill(c_.begin(), c_.end(), 0.0f);
}

void NativeDecoder::step(std::span<const int64_t> codes, std::span<float> mesh) {
  const DecoderWeights& d = *w_;
  const Int8Matrix& b = d.bottleneck;
  const size_t n = static_cast<size_t>(b.rows);
  const auto lrelu = [&](float v) { return v > 0.0f ? v : v * d.slope; };
  // Bottleneck on [one-hot codes, last skip]: the one-hot part picks one column per head.
  for (size_t r = 0; r < n; ++r) {
    const int8_t* row = b.q + r * b.cols;
    int32_t s = 0;
    for (int h = 0; h < d.heads; ++h)
      s += row[static_cast<size_t>(h) * d.classes + static_cast<size_t>(codes[h])];
    x_[r] = lrelu(top_[r] + b.scale[r] * static_cast<float>(s));
  }
  // The LSTM layers (PyTorch's gate order i, f, g, o), then the residual connection.
  const float* in = x_.data();
  for (size_t l = 0; l < d.lstm.size(); ++l) {
    const DecoderWeights::Lstm& cell = d.lstm[l];
    float* h = h_.data() + l * n;
    float* c = c_.data() + l * n;
    // Inputs quantized to 8 bits, as the file's dynamically quantized LSTM does.
    xq_.quantize({in, n});
    cell.ih.apply_quantized(xq_, gates_.data());
    xq_.quantize({h, n});
    cell.hh.apply_quantized(xq_, y_.data());
    for (size_t k = 0; k < 4 * n; ++k) gates_[k] += y_[k];
    for (size_t k = 0; k < n; ++k) {
      const float i = sigmoid(gates_[k]), f = sigmoid(gates_[n + k]);
      const float g = std::tanh(gates_[2 * n + k]), o = sigmoid(gates_[3 * n + k]);
      c[k] = f * c[k] + i * g;
      h[k] = o * std::tanh(c[k]);
    }
    in = h;
  }
  if (!d.lstm.empty()) {
    for (size_t k = 0; k < n; ++k) x_[k] = d.lstm_residual ? x_[k] + in[k] : in[k];
  }
  // Up: each layer but the last with leaky ReLU and the matching encoder activation added
  // (the skips in reverse, the template itself excluded); the last one straight into the mesh.
  const size_t ups = d.up.size();
  size_t skip_end = skips_.size() - n;  // the end of the skip before the last
  for (size_t i = 0; i + 1 < ups; ++i) {
    const Int8Matrix& m = d.up[i];
    xq_.quantize({x_.data(), static_cast<size_t>(m.cols)});
    m.apply_quantized(xq_, y_.data());
    const size_t rows = static_cast<size_t>(m.rows);
    const float* skip = skips_.data() + skip_end - rows;
    for (size_t k = 0; k < rows; ++k) x_[k] = lrelu(y_[k]) + skip[k];
    skip_end -= rows;
  }
  const Int8Matrix& last = d.up.back();
  xq_.quantize({x_.data(), static_cast<size_t>(last.cols)});
  last.apply_quantized(xq_, mesh.data(), d.expr_std, mesh_add_);
}

}  // namespace mt::inference
