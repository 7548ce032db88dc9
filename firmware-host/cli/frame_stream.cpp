#include "frame_stream.h"

#include <signal.h>

#include <algorithm>
#include <thread>

#include "mt/core/clock.h"

namespace mt::cli {
namespace {

volatile sig_atomic_t g_stop = 0;

extern "C" void on_stop_signal(int) { g_stop = 1; }

Errc errc_from_client(int code) {
  switch (code) {
    case MT_CLIENT_E_NOENT:
      return Errc::kNotFound;
    case MT_CLIENT_E_ACCESS:
      return Errc::kPermissionDenied;
    case MT_CLIENT_E_NOT_READY:
      return Errc::kBusy;
    case MT_CLIENT_E_VERSION:
      return Errc::kBadFormat;
    case MT_CLIENT_E_CORRUPT:
      return Errc::kCorrupt;
    case MT_CLIENT_E_TIMEOUT:
      return Errc::kTimeout;
    case MT_CLIENT_E_CLOSED:
    case MT_CLIENT_E_WRITER_GONE:
      return Errc::kClosed;
    case MT_CLIENT_E_OWNER:
      return Errc::kPermissionDenied;
    case MT_CLIENT_E_INVALID:
    case MT_CLIENT_E_CAPACITY:
      return Errc::kInvalidArgument;
    default:
      return Errc::kIo;
  }
}

constexpr int kSliceMs = 100;  // how often a wait looks at the stop flag

}  // namespace

void install_stop_signals() {
  struct sigaction sa {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sa.sa_flags = 0;  // no SA_RESTART: a futex wait returns EINTR
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

bool stop_requested() { return g_stop != 0; }

FrameStream::FrameStream(ClientPtr client)
    : client_(std::move(client)),
      positions_(static_cast<std::size_t>(mt_client_vertex_count(client_.get())) * 3),
      weights_(mt_client_weight_count(client_.get())),
      generation_(mt_client_generation(client_.get())) {}

std::vector<std::string> FrameStream::weight_names() const {
  std::vector<std::string> names;
  for (uint32_t i = 0; i < mt_client_weight_count(client_.get()); ++i)
    names.emplace_back(mt_client_weight_name(client_.get(), i));
  return names;
}

Expected<std::unique_ptr<FrameStream>> FrameStream::open(const std::string& name, int wait_ms) {
  char err[512];
  mt_client* raw = nullptr;
  const int64_t deadline_ns = monotonic_now_ns() + int64_t{std::max(wait_ms, 0)} * kNsPerMs;
  for (;;) {
    const int rc = mt_client_open(name.c_str(), &raw, err, sizeof err);
    if (rc == MT_CLIENT_OK) break;
    // Absent, still being created, or closed by (or left by the death of) a writer that is
    // about to be replaced: what a reader started before (or during a restart of) the daemon
    // sees. Anything else is final.
    const bool transient = rc == MT_CLIENT_E_NOENT || rc == MT_CLIENT_E_NOT_READY ||
                           rc == MT_CLIENT_E_CLOSED || rc == MT_CLIENT_E_WRITER_GONE;
    if (!transient || monotonic_now_ns() >= deadline_ns) {
      std::string message = err;
      if (transient && wait_ms > 0)
        message += " (waited " + std::to_string(wait_ms) + " ms)";
      return Error(errc_from_client(rc), message);
    }
    if (stop_requested()) return Error(Errc::kEndOfStream, "stopped by a signal");
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return std::unique_ptr<FrameStream>(new FrameStream(ClientPtr(raw)));
}

Status FrameStream::reattach(int64_t deadline_ns) {
  for (;;) {
    const int rc = mt_client_reopen(client_.get());
    if (rc == MT_CLIENT_OK) break;
    if (rc != MT_CLIENT_E_NOENT && rc != MT_CLIENT_E_NOT_READY && rc != MT_CLIENT_E_CLOSED &&
        rc != MT_CLIENT_E_WRITER_GONE)
      return Error(errc_from_client(rc), mt_client_last_error(client_.get()));
    if (stop_requested()) return Error(Errc::kEndOfStream, "stopped by a signal");
    if (monotonic_now_ns() >= deadline_ns)
      return Error(Errc::kTimeout, std::string("writer gone and not back: ") +
                                            mt_client_last_error(client_.get()));
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (mt_client_generation(client_.get()) != generation_) {
    generation_ = mt_client_generation(client_.get());
    ++restarts_;
    last_frame_ = MT_CLIENT_ANY_FRAME;
    new_writer_ = true;
    positions_.assign(static_cast<std::size_t>(mt_client_vertex_count(client_.get())) * 3, 0.0f);
    weights_.assign(mt_client_weight_count(client_.get()), 0.0f);
  }
  return Status::Ok();
}

Status FrameStream::next(int timeout_ms) {
  const int64_t deadline =
      timeout_ms < 0 ? INT64_MAX : monotonic_now_ns() + int64_t{timeout_ms} * kNsPerMs;
  new_writer_ = false;  // reattach() sets it when the writer changed
  for (;;) {
    if (stop_requested()) return Error(Errc::kEndOfStream, "stopped by a signal");
    const int64_t left_ms = (deadline - monotonic_now_ns()) / kNsPerMs;
    const int slice = static_cast<int>(std::clamp<int64_t>(left_ms, 0, kSliceMs));
    const int rc =
        mt_client_wait_frame(client_.get(), last_frame_, slice, positions_.data(),
                             positions_.size(), weights_.data(), weights_.size(), &info_);
    if (rc == MT_CLIENT_OK) {
      last_frame_ = info_.frame_number;
      return Status::Ok();
    }
    if (rc == MT_CLIENT_E_RESTARTED || rc == MT_CLIENT_E_CLOSED || rc == MT_CLIENT_E_WRITER_GONE) {
      MT_RETURN_IF_ERROR(reattach(deadline));
      continue;
    }
    if (rc == MT_CLIENT_E_TIMEOUT || rc == MT_CLIENT_E_INTERRUPTED || rc == MT_CLIENT_E_BUSY) {
      if (monotonic_now_ns() >= deadline)
        return Error(Errc::kTimeout, std::string("no frame from ") +
                                              mt_client_name(client_.get()) + " within " +
                                              std::to_string(timeout_ms) + " ms");
      continue;
    }
    return Error(errc_from_client(rc), mt_client_last_error(client_.get()));
  }
}

}  // namespace mt::cli
