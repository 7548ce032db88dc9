// What the fuzz targets share: the parsers that read a path get the input through a file of
// this process's own, rewritten and removed on every run.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace mt::fuzz {

// A file in the temporary folder named after the process and `suffix` (the extension the
// parser looks at: ".toml", ".obj", ...): created with the bytes on construction, removed on
// destruction.
class InputFile {
 public:
  InputFile(const uint8_t* data, std::size_t size, const std::string& suffix);
  ~InputFile();
  InputFile(const InputFile&) = delete;
  InputFile& operator=(const InputFile&) = delete;
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

}  // namespace mt::fuzz
