// Internal to mt_talker: a helper process that forks one short-lived worker per request, for
// speech engines whose library keeps global mutable state (results that depend on what was
// synthesised before, rand(), exit() on error), so that every request starts from the same
// state, requests run in parallel on several cores, and a crash or exit() in the library ends
// one worker, not the caller. flite_engine.cpp uses it; speech.cpp has the espeak-ng form of
// the same design (its own wire format), see speech.h.
//
// How it works: start() forks the helper ("zygote") from the calling process. The helper runs
// `prepare` once (load voices, lexicons), then for each request forks a worker that runs
// `work(request)` and writes the reply back through a pipe the caller passed along with the
// request (SCM_RIGHTS), then _exit()s. The helper is single-threaded, so forking from it is
// safe whatever the caller's threads do; but start() itself forks the caller: call it before
// starting threads where you can (a lock another thread holds at that moment would stay locked
// in the helper; glibc's malloc is safe, AddressSanitizer's allocator is not).
#pragma once

#include <cstddef>
#include <memory>
#include <string>

#include "mt/core/error.h"
#include "mt/core/posix.h"

namespace mt::talker::detail {

class ForkServer {
 public:
  // Runs once in the helper, before it serves requests.
  using PrepareFn = void (*)();
  // Runs in a worker (a fresh single-threaded process): one request → one reply. May call
  // anything but must not start threads; the worker _exit()s after it returns.
  using WorkFn = std::string (*)(const std::string& request);

  // The largest request call() takes (one datagram, below the socket's default send buffer).
  static constexpr std::size_t kMaxRequest = 60 * 1024;
  // The largest reply call() accepts (kCorrupt beyond).
  static constexpr std::size_t kMaxReply = std::size_t{1} << 30;

  // Forks the helper. `name` appears in errors ("the flite helper process has ended").
  // Errors: kIo (socketpair, fork).
  static Expected<std::unique_ptr<ForkServer>> start(const std::string& name, PrepareFn prepare,
                                                     WorkFn work);

  // Closing the socket ends the helper (it also ends when this process does).
  ~ForkServer() = default;
  ForkServer(const ForkServer&) = delete;
  ForkServer& operator=(const ForkServer&) = delete;

  // Sends `request` to a new worker and returns its reply. Thread-safe, calls run in parallel
  // (each has its own worker). Errors, prefixed with `what`: kInvalidArgument (request over
  // kMaxRequest), kInternal (the worker ended without a whole reply: it crashed, exit()ed or
  // could not be forked; or the helper has ended), kCorrupt (bad reply framing), kIo.
  Expected<std::string> call(const std::string& request, const std::string& what) const;

 private:
  ForkServer(std::string name, int fd) : name_(std::move(name)), sock_(fd) {}
  std::string name_;
  UniqueFd sock_;
};

}  // namespace mt::talker::detail
