#include "mt/mesh/detail/file_util.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <bit>
#include <cerrno>
#include <cstring>

#include "mt/core/posix.h"

namespace mt::mesh::detail {
namespace {

Expected<UniqueFd> open_for_reading(const std::string& path) {
  UniqueFd fd(::open(path.c_str(), O_RDONLY | O_CLOEXEC));
  if (!fd.valid()) {
    const int err = errno;
    if (err == ENOENT) return Error(Errc::kNotFound, path + ": no such file");
    return errno_error("open", path, err);
  }
  return fd;
}

// Reads exactly `size` bytes into `dst`.
Status read_exactly(int fd, const std::string& path, char* dst, std::size_t size) {
  std::size_t done = 0;
  while (done < size) {
    const ssize_t n = ::read(fd, dst + done, size - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno_error("read", path, errno);
    }
    if (n == 0) return Error(Errc::kIo, path + ": file shrank while being read");
    done += static_cast<std::size_t>(n);
  }
  return Status::Ok();
}

Expected<std::size_t> file_size(int fd, const std::string& path) {
  struct stat st {};
  if (::fstat(fd, &st) != 0) return errno_error("fstat", path, errno);
  if (!S_ISREG(st.st_mode)) return Error(Errc::kBadFormat, path + ": not a regular file");
  return static_cast<std::size_t>(st.st_size);
}

// Opens a float32 array file and checks that it holds exactly `count` values.
Expected<UniqueFd> open_f32_file(const std::string& path, std::size_t count,
                                 const std::string& shape_text) {
  auto fd = open_for_reading(path);
  if (!fd) return fd.error();
  auto size = file_size(fd->get(), path);
  if (!size) return size.error();
  const std::size_t expected = count * sizeof(float);
  if (*size != expected) {
    return Error(Errc::kCorrupt, path + ": " + std::to_string(*size) + " bytes, expected " +
                                     std::to_string(expected) + " (shape " + shape_text +
                                     " × 4 bytes)");
  }
  return fd;
}

}  // namespace

Expected<std::string> read_text_file(const std::string& path) {
  auto fd = open_for_reading(path);
  if (!fd) return fd.error();
  auto size = file_size(fd->get(), path);
  if (!size) return size.error();
  std::string bytes(*size, '\0');
  MT_RETURN_IF_ERROR(read_exactly(fd->get(), path, bytes.data(), bytes.size()));
  return bytes;
}

Expected<std::vector<float>> read_f32_file(const std::string& path, std::size_t count,
                                           const std::string& shape_text) {
  auto fd = open_f32_file(path, count, shape_text);
  if (!fd) return fd.error();
  const std::size_t expected = count * sizeof(float);
  std::vector<float> values(count);
  MT_RETURN_IF_ERROR(
      read_exactly(fd->get(), path, reinterpret_cast<char*>(values.data()), expected));
  if constexpr (std::endian::native == std::endian::big) {
    for (float& v : values) {
      uint32_t u;
      std::memcpy(&u, &v, sizeof u);
      u = __builtin_bswap32(u);
      std::memcpy(&v, &u, sizeof u);
    }
  }
  return values;
}

Expected<std::shared_ptr<const float>> map_f32_file(const std::string& path, std::size_t count,
                                                    const std::string& shape_text) {
  const auto copy = [&]() -> Expected<std::shared_ptr<const float>> {
    auto values = read_f32_file(path, count, shape_text);
    if (!values) return values.error();
    auto owner = std::make_shared<std::vector<float>>(std::move(*values));
    return std::shared_ptr<const float>(owner, owner->data());  // aliasing: keeps the vector
  };
  if constexpr (std::endian::native != std::endian::little) return copy();
  auto fd = open_f32_file(path, count, shape_text);
  if (!fd) return fd.error();
  const std::size_t expected = count * sizeof(float);
  if (expected == 0) return copy();
  void* map = ::mmap(nullptr, expected, PROT_READ, MAP_PRIVATE | MAP_POPULATE, fd->get(), 0);
  if (map == MAP_FAILED) return copy();
  return std::shared_ptr<const float>(static_cast<const float*>(map), [expected](const float* p) {
    ::munmap(const_cast<float*>(p), expected);
  });
}

Status write_file(const std::string& path, std::string_view bytes) {
  UniqueFd fd(::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644));
  if (!fd.valid()) return errno_error("open", path + ", O_WRONLY|O_CREAT|O_TRUNC", errno);
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd.get(), bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      return errno_error("write", path, errno);
    }
    done += static_cast<std::size_t>(n);
  }
  if (::close(fd.release()) != 0) return errno_error("close", path, errno);
  return Status::Ok();
}

std::string f32_bytes(const std::vector<float>& values) {
  std::string bytes(values.size() * sizeof(float), '\0');
  std::memcpy(bytes.data(), values.data(), bytes.size());
  if constexpr (std::endian::native == std::endian::big) {
    for (std::size_t i = 0; i < bytes.size(); i += 4) {
      std::swap(bytes[i], bytes[i + 3]);
      std::swap(bytes[i + 1], bytes[i + 2]);
    }
  }
  return bytes;
}

std::string join(const std::string& dir, const std::string& name) {
  if (dir.empty()) return name;
  return dir.back() == '/' ? dir + name : dir + "/" + name;
}

}  // namespace mt::mesh::detail
