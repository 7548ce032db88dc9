#include "mt/render/png.h"

#include <fcntl.h>
#include <png.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <vector>

#include "mt/core/posix.h"

namespace mt::render {

Status write_png(const std::string& path, const Image& image) {
  const std::string what = "writing PNG " + path;
  if (image.empty() || image.rgb.size() != static_cast<std::size_t>(image.width) * image.height * 3)
    return Error(Errc::kInvalidArgument, what + ": image " + std::to_string(image.width) + "x" +
                                             std::to_string(image.height) + " with " +
                                             std::to_string(image.rgb.size()) +
                                             " bytes is not a valid RGB image");
  // libpng's simplified API: no setjmp/longjmp in our code.
  png_image png{};
  png.version = PNG_IMAGE_VERSION;
  png.width = static_cast<png_uint_32>(image.width);
  png.height = static_cast<png_uint_32>(image.height);
  png.format = PNG_FORMAT_RGB;
  png_alloc_size_t size = 0;
  std::vector<uint8_t> encoded;
  bool ok = png_image_write_to_memory(&png, nullptr, &size, 0, image.rgb.data(), 0, nullptr) != 0;
  if (ok) {
    encoded.resize(size);
    ok = png_image_write_to_memory(&png, encoded.data(), &size, 0, image.rgb.data(), 0, nullptr) !=
         0;
    encoded.resize(size);
  }
  if (!ok) {
    Error e(Errc::kInternal, what + ": libpng: " + png.message);
    png_image_free(&png);
    return e;
  }
  png_image_free(&png);
  Status st = write_file_atomically(
      path, std::string_view(reinterpret_cast<const char*>(encoded.data()), encoded.size()));
  if (!st.ok()) return Error(st.error()).context(what);
  return Status::Ok();
}

Expected<Image> read_png(const std::string& path) {
  const std::string what = "reading PNG " + path;
  if (::access(path.c_str(), R_OK) != 0) return errno_error("access", path, errno).context(what);
  png_image png{};
  png.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&png, path.c_str())) {
    Error e(Errc::kBadFormat, what + ": libpng: " + png.message);
    png_image_free(&png);
    return e;
  }
  png.format = PNG_FORMAT_RGB;
  Image image(static_cast<int>(png.width), static_cast<int>(png.height));
  if (image.rgb.size() != PNG_IMAGE_SIZE(png) ||
      !png_image_finish_read(&png, nullptr, image.rgb.data(), 0, nullptr)) {
    Error e(Errc::kBadFormat, what + ": libpng: " + png.message);
    png_image_free(&png);
    return e;
  }
  png_image_free(&png);
  return image;
}

}  // namespace mt::render
