// PNG files (libpng), 8-bit RGB.
#pragma once

#include <string>

#include "mt/core/error.h"
#include "mt/render/image.h"

namespace mt::render {

// Writes `image` to `path` through a temporary file beside it that is renamed at the end,
// so that a failure leaves no partial file. Errors name the file: kInvalidArgument (empty
// image or wrong buffer size), kNotFound / kPermissionDenied / kIo from the file system.
Status write_png(const std::string& path, const Image& image);

// Reads any PNG that libpng can convert to 8-bit RGB (libpng composites an alpha channel).
// Errors name the file: kNotFound, kBadFormat (not a PNG, corrupt), kIo.
Expected<Image> read_png(const std::string& path);

}  // namespace mt::render
