// Wrap each C call once (STYLE.md §8). A failing POSIX or C-library call becomes an Error
// that names the call, its arguments and errno, mapped to the project's error codes.
#pragma once

#include <unistd.h>

#include <cerrno>
#include <string>
#include <string_view>
#include <utility>

#include "mt/core/error.h"

namespace mt {

// errno (or a negative errno as alsa-lib and libgpiod return it) → Errc.
Errc errc_from_errno(int err);

// Error "<call>(<args>) failed: <strerror> (errno <n>)".
Error errno_error(const std::string& call, const std::string& args, int err);

// For calls that return a negative errno on failure (alsa-lib, libgpiod, many syscalls
// wrappers): Ok when rc >= 0, otherwise errno_error(call, args, -rc).
Status check_neg_errno(long rc, const std::string& call, const std::string& args);

// RAII file descriptor (STYLE.md §9).
class UniqueFd {
 public:
  UniqueFd() = default;
  explicit UniqueFd(int fd) : fd_(fd) {}
  UniqueFd(UniqueFd&& o) noexcept : fd_(std::exchange(o.fd_, -1)) {}
  UniqueFd& operator=(UniqueFd&& o) noexcept {
    if (this != &o) reset(std::exchange(o.fd_, -1));
    return *this;
  }
  UniqueFd(const UniqueFd&) = delete;
  UniqueFd& operator=(const UniqueFd&) = delete;
  ~UniqueFd() { reset(); }
  int get() const { return fd_; }
  bool valid() const { return fd_ >= 0; }
  int release() { return std::exchange(fd_, -1); }
  void reset(int fd = -1) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = fd;
  }

 private:
  int fd_ = -1;
};

// Ok when `path` is a regular file (or a link to one). Otherwise an error that names `what`
// ("audio file", "model file", ...), the path and the real cause: kNotFound "<what> <path> does
// not exist", kInvalidArgument "... is a directory" or "... is not a regular file (a FIFO,
// socket or device)", or the failing stat() call (permission denied on a folder above it).
Status check_regular_file(const std::string& path, const std::string& what);

// Writes `data` to a temporary file beside `path` (mode 0644) and renames it over `path`: a
// reader sees the old file or the whole new one, never a part. Errors name the call and file.
Status write_file_atomically(const std::string& path, std::string_view data);

}  // namespace mt
