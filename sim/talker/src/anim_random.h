// Portable seeded randomness for the animation (animation.h, "Determinism"): std::mt19937_64
// streams with the project's own transforms, because std:: distributions differ between
// standard libraries. Internal to mt_talker.
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>

namespace mt::talker::anim {

// SplitMix64 (Steele, Lea & Flood, "Fast splittable pseudorandom number generators",
// OOPSLA 2014): decorrelated stream seeds from one sequence seed.
inline uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// Independent streams of one sequence.
enum class Stream : uint64_t { kStyle = 1, kBlink, kGaze, kBrow, kIdle, kMouthIdle };

class Rng {
 public:
  Rng(uint64_t seed, Stream stream)
      : gen_(splitmix64(seed ^ splitmix64(static_cast<uint64_t>(stream)))) {}

  // [0, 1) with 53 random bits.
  double uniform() { return static_cast<double>(gen_() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  bool chance(double p) { return uniform() < p; }
  // Standard normal, Box-Muller (one value per call, the second discarded: simpler state).
  double normal() {
    const double u1 = 1.0 - uniform();  // (0, 1]
    const double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
  }
  // Gamma(shape, scale), shape ≥ 1: Marsaglia & Tsang, "A simple method for generating gamma
  // variables", ACM TOMS 26(3), 2000.
  double gamma(double shape, double scale) {
    const double d = shape - 1.0 / 3.0;
    const double c = 1.0 / std::sqrt(9.0 * d);
    for (;;) {
      double x = 0.0, v = 0.0;
      do {
        x = normal();
        v = 1.0 + c * x;
      } while (v <= 0.0);
      v = v * v * v;
      const double u = uniform();
      if (u < 1.0 - 0.0331 * x * x * x * x) return d * v * scale;
      if (std::log(u) < 0.5 * x * x + d * (1.0 - v + std::log(v))) return d * v * scale;
    }
  }
  // Exponential with the given mean.
  double exponential(double mean) { return -mean * std::log(1.0 - uniform()); }

 private:
  std::mt19937_64 gen_;
};

// Slow smooth noise in about [-1, 1]: a sum of three sinusoids of random frequency in
// [f_lo, f_hi] Hz and random phase. Deterministic, cheap to evaluate at any time.
class SlowNoise {
 public:
  SlowNoise() = default;
  SlowNoise(Rng& rng, double f_lo, double f_hi) {
    for (int i = 0; i < 3; ++i) {
      freq_[i] = 2.0 * std::numbers::pi * rng.uniform(f_lo, f_hi);
      phase_[i] = 2.0 * std::numbers::pi * rng.uniform();
    }
  }
  double at(double t) const {
    return (std::sin(freq_[0] * t + phase_[0]) + std::sin(freq_[1] * t + phase_[1]) +
            std::sin(freq_[2] * t + phase_[2])) /
           2.2;
  }

 private:
  double freq_[3] = {0, 0, 0};
  double phase_[3] = {0, 0, 0};
};

inline double smoothstep01(double x) {
  x = x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x);
  return x * x * (3.0 - 2.0 * x);
}
inline double smoothstep(double e0, double e1, double x) {
  return smoothstep01((x - e0) / (e1 - e0));
}

}  // namespace mt::talker::anim
