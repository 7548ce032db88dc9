#include "mt/inference/gumbel.h"

#include <cmath>

namespace mt::inference {

uint64_t splitmix64(uint64_t z) {
  z += 0x9E3779B97F4A7C15ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

void gumbel_frame(uint64_t seed, int64_t t, int heads, int classes, std::span<float> out) {
  const uint64_t key = splitmix64(seed);
  const uint64_t base =
      static_cast<uint64_t>(t) * static_cast<uint64_t>(heads) * static_cast<uint64_t>(classes);
  const size_t n = static_cast<size_t>(heads) * static_cast<size_t>(classes);
  for (size_t i = 0; i < n && i < out.size(); ++i) {
    const uint64_t x = splitmix64(key + base + i);
    const double u = (static_cast<double>(x >> 11) + 0.5) * 0x1.0p-53;
    out[i] = static_cast<float>(-std::log(-std::log(u)));
  }
}

}  // namespace mt::inference
