// The container of a device model file (docs/runtime.md, "Device model files"): meta.json
// and named arrays, written by the lab from a TorchScript file and read by the device runtime
// without libtorch. The file is read into memory once and the arrays are used in place.
//
// Layout, little-endian:
//   magic "MTDEVICE" (8 bytes), u32 version (kNativeFileVersion), u32 array count N,
//   u64 meta.json bytes, meta.json,
//   N entries: u16 name bytes, name, u8 type (0 f32, 1 i8, 2 i32), u8 rank, u32 dims[rank],
//              u64 offset of the data from the start of the file (a multiple of 64),
//   the arrays' data, then the SHA-256 of everything before it (32 bytes).
// A reader checks the digest before it reads anything else, so a truncated or altered file is
// refused as a whole (kCorrupt naming the file), never half read.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mt/core/error.h"

namespace mt::inference {

inline constexpr uint32_t kNativeFileVersion = 1;

enum class ArrayType : uint8_t { kF32 = 0, kI8 = 1, kI32 = 2 };

// Whether the first bytes of `path` are the device model file's magic (false if unreadable).
bool is_native_file(const std::string& path);

class NativeFileWriter {
 public:
  // Copies the values; dims' product must be the span's size (else write() fails, kInternal).
  void add(std::string name, std::vector<uint32_t> dims, std::span<const float> values);
  void add(std::string name, std::vector<uint32_t> dims, std::span<const int8_t> values);
  void add(std::string name, std::vector<uint32_t> dims, std::span<const int32_t> values);
  // The whole file, written atomically (write_file_atomically).
  Status write(const std::string& path, std::string_view meta_json) const;

 private:
  struct Entry {
    std::string name;
    ArrayType type;
    std::vector<uint32_t> dims;
    std::vector<uint8_t> bytes;
  };
  void add_bytes(std::string name, ArrayType type, std::vector<uint32_t> dims, const void* data,
                 size_t count, size_t elem);
  std::vector<Entry> entries_;
  std::string error_;  // the first add() whose shape did not fit its values
};

class NativeFile {
 public:
  // Reads and checks the file: kNotFound / kInvalidArgument (check_regular_file), kBadFormat
  // (not a device model file, or another version), kCorrupt (digest, entries out of bounds).
  static Expected<std::shared_ptr<const NativeFile>> open(const std::string& path);
  ~NativeFile();
  NativeFile(const NativeFile&) = delete;
  NativeFile& operator=(const NativeFile&) = delete;

  const std::string& path() const { return path_; }
  const std::string& meta_json() const { return meta_; }
  bool has(const std::string& name) const;
  // The array `name` with exactly `dims` (an empty dims accepts any shape: read it with
  // dims_of). kCorrupt naming the file and the array when it is missing, of another type or
  // of another shape.
  Expected<std::span<const float>> f32(const std::string& name,
                                       const std::vector<uint32_t>& dims) const;
  Expected<std::span<const int8_t>> i8(const std::string& name,
                                       const std::vector<uint32_t>& dims) const;
  Expected<std::span<const int32_t>> i32(const std::string& name,
                                         const std::vector<uint32_t>& dims) const;
  Expected<std::vector<uint32_t>> dims_of(const std::string& name) const;

 private:
  NativeFile() = default;
  struct Entry {
    std::string name;
    ArrayType type;
    std::vector<uint32_t> dims;
    const uint8_t* data = nullptr;
    size_t count = 0;
  };
  Expected<const Entry*> find(const std::string& name, ArrayType type,
                              const std::vector<uint32_t>& dims) const;
  std::string path_, meta_;
  std::vector<Entry> entries_;
  void* map_ = nullptr;
  size_t size_ = 0, capacity_ = 0;
};

}  // namespace mt::inference
