// Errors as values at module boundaries (STYLE.md §7): every fallible call that crosses
// hal/, shm or the daemon loop returns Status or Expected<T>; nothing throws across them.
#pragma once

#include <cassert>
#include <optional>
#include <string>
#include <utility>
#include <variant>

namespace mt {

enum class Errc {
  kOk = 0,
  kInvalidArgument,  // a value given by the caller is out of range or malformed
  kNotFound,         // file, device, segment or line does not exist
  kPermissionDenied,
  kNotSupported,     // the back end cannot do this; an answer, not a crash (STYLE.md §3)
  kBadFormat,        // sample format, rate, channels or a file's contents are unusable
  kDeviceGone,       // the device disappeared (unplugged); may come back
  kOverrun,          // samples were lost because the reader was late
  kTimeout,          // nothing arrived within the time allowed
  kBusy,             // someone else holds the resource (a second writer)
  kCorrupt,          // data failed validation (bad magic, sizes, offsets)
  kEndOfStream,      // a finite source has delivered everything
  kClosed,           // the object is not open
  kIo,               // any other operating-system failure
  kInternal,
};

// Short stable name of a code ("device_gone"), for logs and --json output.
const char* errc_name(Errc code);

class Error {
 public:
  Error(Errc code, std::string message) : code_(code), message_(std::move(message)) {}
  Errc code() const { return code_; }
  const std::string& message() const { return message_; }
  // "<message> [<code name>]"
  std::string to_string() const;
  // Prepends context: "opening model: <message>".
  Error& context(const std::string& what) {
    message_ = what + ": " + message_;
    return *this;
  }

 private:
  Errc code_;
  std::string message_;
};

// Holds either a T or an Error. Modelled on std::expected (C++23), which g++ 12 lacks.
template <typename T>
class [[nodiscard]] Expected {
 public:
  Expected(T value) : v_(std::in_place_index<0>, std::move(value)) {}  // NOLINT: implicit on purpose
  Expected(Error error) : v_(std::in_place_index<1>, std::move(error)) {}  // NOLINT
  bool ok() const { return v_.index() == 0; }
  explicit operator bool() const { return ok(); }
  T& value() & {
    assert(ok());
    return std::get<0>(v_);
  }
  const T& value() const& {
    assert(ok());
    return std::get<0>(v_);
  }
  T&& value() && {
    assert(ok());
    return std::get<0>(std::move(v_));
  }
  T* operator->() { return &value(); }
  const T* operator->() const { return &value(); }
  T& operator*() & { return value(); }
  const T& operator*() const& { return value(); }
  const Error& error() const {
    assert(!ok());
    return std::get<1>(v_);
  }
  Error& error() {
    assert(!ok());
    return std::get<1>(v_);
  }

 private:
  std::variant<T, Error> v_;
};

// Success or an Error.
class [[nodiscard]] Status {
 public:
  Status() = default;
  Status(Error error) : error_(std::move(error)) {}  // NOLINT: implicit on purpose
  static Status Ok() { return Status(); }
  bool ok() const { return !error_.has_value(); }
  explicit operator bool() const { return ok(); }
  const Error& error() const {
    assert(!ok());
    return *error_;
  }
  Errc code() const { return ok() ? Errc::kOk : error_->code(); }

 private:
  std::optional<Error> error_;
};

}  // namespace mt

// Returns early from the enclosing function if `expr` (a Status) failed.
#define MT_RETURN_IF_ERROR(expr)                 \
  do {                                           \
    ::mt::Status mt_status_ = (expr);            \
    if (!mt_status_.ok()) return mt_status_.error(); \
  } while (0)
