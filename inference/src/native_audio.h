// The audio encoder's streaming step, natively (no libtorch): what AudioEncoder.step() in
// training/networks.py does for an int8 file, on the file's own qint8 weights read at load.
// A mel frame is ~0.6 M multiply-adds; TorchScript spent ~0.3 ms (float) to ~1 ms (dynamic
// quantization) per mel frame on splits, concatenations and per-call quantization around them.
// See docs/runtime.md, "Native steps".
#pragma once

#include <memory>
#include <span>
#include <vector>

#include "int8_matrix.h"

namespace mt::inference {

struct AudioWeights {
  int n_mels = 0, channels = 0, pool = 0;
  int window = 0;  // mel frames in a code's window (initial_state's run of silence)
  float slope = 0.0f;
  struct Conv {
    int cin = 0, taps = 0, dilation = 1;
    Int8Matrix lin;  // cout × (taps · cin), input: the taps oldest first
    int span() const { return (taps - 1) * dilation; }
  };
  Conv first;               // n_mels -> channels
  std::vector<Conv> convs;  // channels -> channels, residual averaging
  Int8Matrix out;           // channels -> code
  std::vector<float> mel_mean, mel_std;

  // The state's layout, AudioEncoder.state_sizes: each conv's input history (span × cin,
  // oldest first), then the ring of the last `pool` top-layer outputs.
  std::vector<int> state_sizes() const;
  int state_size() const;
  int code_size() const { return out.rows; }
};

class NativeAudio {
 public:
  explicit NativeAudio(std::shared_ptr<const AudioWeights> w);

  // One new mel frame [n_mels]: updates state [state_size()] in place; writes the code of the
  // window ending at this frame into code [code_size()] unless it is empty.
  void step(std::span<const float> mel, std::span<float> state, std::span<float> code);
  // The state after an unbounded run of `silence` (one mel frame), as
  // AudioEncoder.initial_state: zeros, then `frames` steps of it.
  std::vector<float> initial_state(std::span<const float> silence, int frames);

  const AudioWeights& weights() const { return *w_; }

 private:
  // out = conv(history ++ [x]) and history shifted to end with x.
  void conv(const AudioWeights::Conv& c, std::span<float> history, const float* x, float* out);

  std::shared_ptr<const AudioWeights> w_;
  std::vector<float> x_, h_, y_, cols_, mean_;
  QuantizedVector q_;
};

}  // namespace mt::inference
