// Reproducible Gumbel(0, 1) noise for sampling the context model (STYLE.md §11).
//
// Counter-based, so streaming and whole-sequence sampling, the C++ runtime and the Python
// evaluation (training/model.py gumbel_noise, which transcribes this) draw the same numbers:
// the noise of frame t, head h, class c under `seed` is
//   k = splitmix64(seed)
//   x = splitmix64(k + (t·H + h)·C + c)                      (uint64 arithmetic, wrapping)
//   u = ((x >> 11) + 0.5) · 2^-53                            (uniform in (0, 1), never 0 or 1)
//   g = -ln(-ln u)                                           (double, then rounded to float)
// splitmix64(z): z += 0x9E3779B97F4A7C15; z = (z ^ z>>30)·0xBF58476D1CE4E5B9;
//                z = (z ^ z>>27)·0x94D049BB133111EB; return z ^ z>>31   (Steele et al. 2014).
// Gumbel-max: argmax_c(logits_c + g_c) is a sample of softmax(logits) (MESHTALK.md
// "Sampling"); argmax decoding uses zeros instead.
#pragma once

#include <cstdint>
#include <span>

namespace mt::inference {

uint64_t splitmix64(uint64_t z);

// Writes the H×C noise of frame t into out (heads × classes floats, row-major).
void gumbel_frame(uint64_t seed, int64_t t, int heads, int classes, std::span<float> out);

}  // namespace mt::inference
