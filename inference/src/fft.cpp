#include "mt/inference/fft.h"

#include <cassert>
#include <cmath>
#include <numbers>
#include <string>

namespace mt::inference {
namespace {

bool is_power_of_two(int n) { return n > 0 && (n & (n - 1)) == 0; }

std::complex<float> unit_root(int num, int den) {
  // exp(-2*pi*i*num/den), in double, rounded once to float.
  const double angle =
      -2.0 * std::numbers::pi * static_cast<double>(num) / static_cast<double>(den);
  return {static_cast<float>(std::cos(angle)), static_cast<float>(std::sin(angle))};
}

// a * b without the NaN/Inf recovery path of operator* (C99 Annex G), which costs a
// library call per butterfly under GCC.
inline std::complex<float> mul(std::complex<float> a, std::complex<float> b) {
  return {a.real() * b.real() - a.imag() * b.imag(), a.real() * b.imag() + a.imag() * b.real()};
}

}  // namespace

Expected<RealFft> RealFft::create(int n) {
  if (!is_power_of_two(n) || n < 2 || n > (1 << 20)) {
    return Error(Errc::kInvalidArgument,
                 "FFT size " + std::to_string(n) + " is not a power of two in [2, 1048576]");
  }
  return RealFft(n);
}

RealFft::RealFft(int n) : n_(n) {
  const int m = n / 2;  // complex FFT size
  int log2m = 0;
  while ((1 << log2m) < m) ++log2m;
  bitrev_.resize(static_cast<size_t>(m));
  for (int j = 0; j < m; ++j) {
    int r = 0;
    for (int b = 0; b < log2m; ++b) r |= ((j >> b) & 1) << (log2m - 1 - b);
    bitrev_[static_cast<size_t>(j)] = r;
  }
  tw_.resize(static_cast<size_t>(m / 2));
  for (int j = 0; j < m / 2; ++j) tw_[static_cast<size_t>(j)] = unit_root(j, m);
  split_.resize(static_cast<size_t>(m / 2 + 1));
  for (int k = 0; k <= m / 2; ++k) split_[static_cast<size_t>(k)] = unit_root(k, n);
}

void RealFft::forward(std::span<const float> in, std::span<std::complex<float>> out) const {
  const int m = n_ / 2;
  assert(static_cast<int>(in.size()) == n_);
  assert(static_cast<int>(out.size()) == m + 1);
  std::complex<float>* a = out.data();

  // Pack pairs of real samples into complex values, in bit-reversed order.
  for (int j = 0; j < m; ++j) {
    a[bitrev_[static_cast<size_t>(j)]] = {in[static_cast<size_t>(2 * j)],
                                          in[static_cast<size_t>(2 * j + 1)]};
  }

  // Iterative radix-2 decimation-in-time butterflies over the n/2 complex values.
  for (int len = 2; len <= m; len <<= 1) {
    const int half = len / 2;
    const int stride = m / len;
    for (int base = 0; base < m; base += len) {
      for (int j = 0; j < half; ++j) {
        const std::complex<float> u = a[base + j];
        const std::complex<float> v = mul(a[base + j + half], tw_[static_cast<size_t>(j * stride)]);
        a[base + j] = u + v;
        a[base + j + half] = u - v;
      }
    }
  }

  // Split Z into the spectrum of the real input (see fft.h), in place, pair by pair.
  const float z0r = a[0].real();
  const float z0i = a[0].imag();
  a[0] = {z0r + z0i, 0.0f};
  a[m] = {z0r - z0i, 0.0f};
  for (int k = 1; k <= m / 2; ++k) {
    const std::complex<float> zk = a[k];
    const std::complex<float> zc = std::conj(a[m - k]);
    const std::complex<float> e = 0.5f * (zk + zc);
    const std::complex<float> d = 0.5f * (zk - zc);
    const std::complex<float> o = {d.imag(), -d.real()};  // -i * d
    const std::complex<float> wo = mul(split_[static_cast<size_t>(k)], o);
    a[k] = e + wo;
    a[m - k] = std::conj(e - wo);
  }
}

}  // namespace mt::inference
