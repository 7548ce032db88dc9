// An 8-bit RGB image (what the renderer produces and the PNG and video writers take).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace mt::render {

// Row-major, top row first, 3 bytes per pixel (R, G, B; sRGB-encoded), no row padding.
struct Image {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> rgb;  // width * height * 3 bytes

  Image() = default;
  Image(int w, int h) : width(w), height(h), rgb(static_cast<std::size_t>(w) * h * 3, 0) {}
  bool empty() const { return width <= 0 || height <= 0; }
  uint8_t* pixel(int x, int y) {
    return rgb.data() + (static_cast<std::size_t>(y) * width + x) * 3;
  }
  const uint8_t* pixel(int x, int y) const {
    return rgb.data() + (static_cast<std::size_t>(y) * width + x) * 3;
  }
};

// `left` and `right` next to each other (heights must match; otherwise an empty image).
Image side_by_side(const Image& left, const Image& right);

}  // namespace mt::render
