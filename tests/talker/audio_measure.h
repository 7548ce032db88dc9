// Measurements on synthesised audio that the talker tests share: RMS level of a span and an
// autocorrelation f0 track.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <vector>

#include "mt/sim/wav_file.h"

namespace mt::talker::testing {

// RMS of the samples in [t0, t1) seconds (clamped to the clip), as a fraction of full scale.
inline double rms(const sim::AudioClip& a, double t0, double t1) {
  const auto b = static_cast<std::size_t>(std::max(0.0, t0) * a.sample_rate);
  const auto e = std::min(a.frames(), static_cast<std::size_t>(std::max(0.0, t1) * a.sample_rate));
  double acc = 0.0;
  for (std::size_t i = b; i < e; ++i) acc += a.samples[i] * a.samples[i];
  return e > b ? std::sqrt(acc / static_cast<double>(e - b)) : 0.0;
}

// f0 (Hz) of every clearly voiced 40 ms frame (hop 20 ms): the lag of the highest normalised
// autocorrelation between 60 and 450 Hz, kept when that correlation exceeds 0.7 and the frame
// is within 20 dB of the loudest. Sorted.
inline std::vector<double> f0_track(const sim::AudioClip& a) {
  const int sr = a.sample_rate;
  const std::size_t n = static_cast<std::size_t>(sr) * 40 / 1000;
  double loudest = 0.0;
  for (std::size_t s = 0; s + n < a.frames(); s += n / 2) {
    loudest = std::max(loudest, rms(a, double(s) / sr, double(s + n) / sr));
  }
  std::vector<double> f0;
  for (std::size_t s = 0; s + n < a.frames(); s += n / 2) {
    if (rms(a, double(s) / sr, double(s + n) / sr) < 0.1 * loudest) continue;
    const float* x = a.samples.data() + s;
    double best = 0.0;
    int best_lag = 0;
    for (int lag = sr / 450; lag <= sr / 60; ++lag) {
      double c = 0.0, e1 = 0.0, e2 = 0.0;
      for (std::size_t i = 0; i + lag < n; ++i) {
        c += double(x[i]) * x[i + lag];
        e1 += double(x[i]) * x[i];
        e2 += double(x[i + lag]) * x[i + lag];
      }
      const double r = c / std::sqrt(e1 * e2 + 1e-12);
      if (r > best) {
        best = r;
        best_lag = lag;
      }
    }
    if (best > 0.7) f0.push_back(double(sr) / best_lag);
  }
  std::sort(f0.begin(), f0.end());
  return f0;
}

// Of a sorted track: the median, and the spread p90 - p10 (0 for an empty track).
inline double median(const std::vector<double>& v) { return v.empty() ? 0.0 : v[v.size() / 2]; }
inline double spread(const std::vector<double>& v) {
  return v.empty() ? 0.0 : v[v.size() * 9 / 10] - v[v.size() / 10];
}

}  // namespace mt::talker::testing
