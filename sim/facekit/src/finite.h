// Internal to mt::facekit.
#pragma once

#include <cstddef>

namespace mt::facekit::detail {

// True when none of v[0, n) is NaN or ±inf. Branch-free and vectorised (compose.cpp, -O3).
bool all_finite(const float* v, std::size_t n);

}  // namespace mt::facekit::detail
