#include "mt/core/posix.h"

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

}  // namespace mt
