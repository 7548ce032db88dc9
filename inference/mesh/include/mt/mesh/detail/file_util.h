// Internal: whole-file reads and writes with errors that name the file.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "mt/core/error.h"

namespace mt::mesh::detail {

// The file's bytes. kNotFound when it does not exist, kIo otherwise.
Expected<std::string> read_text_file(const std::string& path);

// Exactly `count` little-endian float32 values. The size must be count × 4 bytes, else
// kCorrupt "<path>: N bytes, expected M (= shape × 4)" with `shape_text` in the message.
Expected<std::vector<float>> read_f32_file(const std::string& path, std::size_t count,
                                           const std::string& shape_text);

// The same check, but the values are mapped read-only (MAP_PRIVATE | MAP_POPULATE) instead of
// copied: no zeroing, no copy, and the page cache is shared by every process that loads the
// model. Falls back to read_f32_file() where mapping fails or the host is big-endian. The
// memory lives as long as the returned pointer (or a copy of it).
Expected<std::shared_ptr<const float>> map_f32_file(const std::string& path, std::size_t count,
                                                    const std::string& shape_text);

// Writes `bytes` to `path` (created or truncated).
Status write_file(const std::string& path, std::string_view bytes);

// Little-endian float32 bytes of `values`.
std::string f32_bytes(const std::vector<float>& values);

// Joins a folder and a file name.
std::string join(const std::string& dir, const std::string& name);

}  // namespace mt::mesh::detail
