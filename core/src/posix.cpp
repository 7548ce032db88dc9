#include "mt/core/posix.h"

#include <fcntl.h>
#include <sys/stat.h>

#include <cstdlib>
#include <cstring>

namespace mt {

Errc errc_from_errno(int err) {
  if (err < 0) err = -err;
  switch (err) {
    case ENOENT: return Errc::kNotFound;
    case EACCES:
    case EPERM: return Errc::kPermissionDenied;
    case EINVAL: return Errc::kInvalidArgument;
    case ENOTSUP: return Errc::kNotSupported;
    case ENODEV:
    case ENXIO:
    case EBADFD:
    case ESHUTDOWN: return Errc::kDeviceGone;
    case EPIPE: return Errc::kOverrun;
    case ETIMEDOUT:
    case EAGAIN: return Errc::kTimeout;
    case EBUSY:
    case EEXIST: return Errc::kBusy;
    default: return Errc::kIo;
  }
}

Error errno_error(const std::string& call, const std::string& args, int err) {
  if (err < 0) err = -err;
  return Error(errc_from_errno(err), call + "(" + args + ") failed: " + std::strerror(err) +
                                         " (errno " + std::to_string(err) + ")");
}

Status check_neg_errno(long rc, const std::string& call, const std::string& args) {
  if (rc >= 0) return Status::Ok();
  return errno_error(call, args, static_cast<int>(-rc));
}

Status check_regular_file(const std::string& path, const std::string& what) {
  const std::string named = what + " " + path;
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) {
    const int err = errno;
    if (err == ENOENT || err == ENOTDIR) return Error(Errc::kNotFound, named + " does not exist");
    return errno_error("stat", named, err);
  }
  if (S_ISDIR(st.st_mode)) return Error(Errc::kInvalidArgument, named + " is a directory");
  if (!S_ISREG(st.st_mode))
    return Error(Errc::kInvalidArgument,
                 named + " is not a regular file (a FIFO, socket or device)");
  return Status::Ok();
}

Status write_file_atomically(const std::string& path, std::string_view data) {
  std::string temp = path + ".tmp-XXXXXX";
  UniqueFd fd(::mkstemp(temp.data()));
  if (!fd.valid()) return errno_error("mkstemp", temp, errno);
  Status st;
  if (::fchmod(fd.get(), 0644) != 0) st = errno_error("fchmod", temp + ", 0644", errno);
  size_t done = 0;
  while (st.ok() && done < data.size()) {
    const ssize_t n = ::write(fd.get(), data.data() + done, data.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0)
      st = errno_error("write", temp, errno);
    else
      done += static_cast<size_t>(n);
  }
  if (st.ok() && ::close(fd.release()) != 0) st = errno_error("close", temp, errno);
  if (st.ok() && ::rename(temp.c_str(), path.c_str()) != 0)
    st = errno_error("rename", temp + ", " + path, errno);
  if (!st.ok()) ::unlink(temp.c_str());
  return st;
}

}  // namespace mt
