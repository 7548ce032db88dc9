#include "mt/core/error.h"

namespace mt {

const char* errc_name(Errc code) {
  switch (code) {
    case Errc::kOk: return "ok";
    case Errc::kInvalidArgument: return "invalid_argument";
    case Errc::kNotFound: return "not_found";
    case Errc::kPermissionDenied: return "permission_denied";
    case Errc::kNotSupported: return "not_supported";
    case Errc::kBadFormat: return "bad_format";
    case Errc::kDeviceGone: return "device_gone";
    case Errc::kOverrun: return "overrun";
    case Errc::kTimeout: return "timeout";
    case Errc::kBusy: return "busy";
    case Errc::kCorrupt: return "corrupt";
    case Errc::kEndOfStream: return "end_of_stream";
    case Errc::kClosed: return "closed";
    case Errc::kIo: return "io";
    case Errc::kInternal: return "internal";
  }
  return "unknown";
}

std::string Error::to_string() const { return message_ + " [" + errc_name(code_) + "]"; }

}  // namespace mt
