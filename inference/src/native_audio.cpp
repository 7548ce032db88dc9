#include "native_audio.h"

#include <cstring>
#include <numeric>

namespace mt::inference {

std::vector<int> AudioWeights::state_sizes() const {
  std::vector<int> s;
  s.push_back(first.span() * first.cin);
  for (const Conv& c : convs) s.push_back(c.span() * c.cin);
  s.push_back(pool * channels);
  return s;
}

int AudioWeights::state_size() const {
  const std::vector<int> s = state_sizes();
  return std::accumulate(s.begin(), s.end(), 0);
}

NativeAudio::NativeAudio(std::shared_ptr<const AudioWeights> w) : w_(std::move(w)) {
  const AudioWeights& a = *w_;
  int widest = a.first.taps * a.first.cin;
  for (const auto& c : a.convs) widest = std::max(widest, c.taps * c.cin);
  x_.resize(static_cast<size_t>(a.n_mels));
  h_.resize(static_cast<size_t>(a.channels));
  y_.resize(static_cast<size_t>(a.channels));
  mean_.resize(static_cast<size_t>(a.channels));
  cols_.resize(static_cast<size_t>(widest));
}

void NativeAudio::conv(const AudioWeights::Conv& c, std::span<float> history, const float* x,
                       float* out) {
  const size_t cin = static_cast<size_t>(c.cin), span = static_cast<size_t>(c.span());
  // The taps: rows 0, d, 2d, ... of [history; x] (span + 1 rows), oldest first.
  for (int k = 0; k < c.taps; ++k) {
    const size_t row = static_cast<size_t>(k * c.dilation);
    const float* src = row < span ? history.data() + row * cin : x;
    std::memcpy(cols_.data() + static_cast<size_t>(k) * cin, src, sizeof(float) * cin);
  }
  if (span > 0) {
    std::memmove(history.data(), history.data() + cin, sizeof(float) * cin * (span - 1));
    std::memcpy(history.data() + cin * (span - 1), x, sizeof(float) * cin);
  }
  // Dynamic quantization of the input, as the int8 file's own Linears do.
  q_.quantize({cols_.data(), static_cast<size_t>(c.taps) * cin});
  c.lin.apply_quantized(q_, out);
}

void NativeAudio::step(std::span<const float> mel, std::span<float> state, std::span<float> code) {
  const AudioWeights& a = *w_;
  const auto lrelu = [&](float v) { return v > 0.0f ? v : v * a.slope; };
  for (size_t i = 0; i < x_.size(); ++i) x_[i] = (mel[i] - a.mel_mean[i]) / a.mel_std[i];
  const size_t ch = static_cast<size_t>(a.channels);
  size_t at = 0;
  const auto part = [&](const AudioWeights::Conv& c) {
    const size_t n = static_cast<size_t>(c.span() * c.cin);
    std::span<float> p = state.subspan(at, n);
    at += n;
    return p;
  };
  conv(a.first, part(a.first), x_.data(), y_.data());
  for (size_t k = 0; k < ch; ++k) h_[k] = lrelu(y_[k]);
  for (const AudioWeights::Conv& c : a.convs) {
    conv(c, part(c), h_.data(), y_.data());
    for (size_t k = 0; k < ch; ++k) h_[k] = 0.5f * (h_[k] + lrelu(y_[k]));
  }
  // The ring of the last `pool` outputs, oldest first.
  float* ring = state.data() + at;
  const size_t pool = static_cast<size_t>(a.pool);
  std::memmove(ring, ring + ch, sizeof(float) * ch * (pool - 1));
  std::memcpy(ring + ch * (pool - 1), h_.data(), sizeof(float) * ch);
  if (code.empty()) return;
  std::fill(mean_.begin(), mean_.end(), 0.0f);
  for (size_t p = 0; p < pool; ++p)
    for (size_t k = 0; k < ch; ++k) mean_[k] += ring[p * ch + k];
  for (float& v : mean_) v /= static_cast<float>(pool);
  q_.quantize(mean_);
  a.out.apply_quantized(q_, code.data());
}

std::vector<float> NativeAudio::initial_state(std::span<const float> silence, int frames) {
  std::vector<float> state(static_cast<size_t>(w_->state_size()), 0.0f);
  for (int i = 0; i < frames; ++i) step(silence, state, {});
  return state;
}

}  // namespace mt::inference
