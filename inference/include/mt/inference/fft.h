// Radix-2 real FFT for the log-mel front end (mel.h). Written here rather than taken from a
// library so that the device build has no FFT dependency and the arithmetic is pinned.
#pragma once

#include <complex>
#include <span>
#include <vector>

#include "mt/core/error.h"

namespace mt::inference {

// Forward DFT of n real samples, n a power of two >= 2:
//   X[k] = sum_{j=0}^{n-1} x[j] * exp(-2*pi*i*j*k/n),  k = 0 .. n/2   (no scaling)
// the same convention as numpy.fft.rfft and torch.fft.rfft.
//
// Method: the n real samples are packed into n/2 complex values z[j] = x[2j] + i*x[2j+1],
// transformed with an iterative decimation-in-time radix-2 complex FFT of size n/2
// (Cooley & Tukey 1965), and split into the spectrum of the real input with
//   E[k] = (Z[k] + conj Z[n/2-k]) / 2,   O[k] = -i (Z[k] - conj Z[n/2-k]) / 2,
//   X[k] = E[k] + W^k O[k],   X[n/2-k] = conj(E[k] - W^k O[k]),   W = exp(-2*pi*i/n)
// (Press et al., Numerical Recipes, 3rd ed., §12.3.2). Twiddles and the bit-reversal table
// are computed once, in double, at construction.
//
// Thread safety: forward() is const and touches only its arguments; one RealFft may be used
// from several threads at once. It allocates nothing.
class RealFft {
 public:
  // kInvalidArgument unless n is a power of two in [2, 2^20].
  static Expected<RealFft> create(int n);

  int size() const { return n_; }
  int bins() const { return n_ / 2 + 1; }

  // in: size() samples. out: bins() values; also used as the work buffer, so it must not
  // alias `in`. Sizes are checked with assert only (hot path); callers pass fixed buffers.
  void forward(std::span<const float> in, std::span<std::complex<float>> out) const;

 private:
  explicit RealFft(int n);

  int n_ = 0;
  std::vector<int> bitrev_;                 // n/2 entries
  std::vector<std::complex<float>> tw_;     // exp(-2*pi*i*j/(n/2)), j < n/4 (complex FFT)
  std::vector<std::complex<float>> split_;  // exp(-2*pi*i*k/n), k <= n/4 (real split)
};

}  // namespace mt::inference
