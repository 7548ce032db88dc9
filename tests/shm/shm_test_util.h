// Helpers shared by the shm test suites: unique segment names, a grid mesh, frames whose
// every coordinate is derived from the frame number (so a reader can prove a copy is whole).
#pragma once

#include <fcntl.h>
#include <grp.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "../support/test_segments.h"
#include "meshtalk/client.h"
#include "mt/shm/writer.h"

namespace mt::shm::testing {

// "/mt-test-<tag>-<pid>-<n>": unique per test and process, so suites may run in parallel.
inline std::string unique_name(const std::string& tag) {
  static std::atomic<int> counter{0};
  return "/mt-test-" + tag + "-" + std::to_string(::getpid()) + "-" + std::to_string(counter++);
}

// Triangles of a w x h vertex grid, two per cell: a manifold mesh of w*h vertices.
inline std::vector<uint32_t> grid_triangles(uint32_t w, uint32_t h) {
  std::vector<uint32_t> t;
  for (uint32_t y = 0; y + 1 < h; ++y) {
    for (uint32_t x = 0; x + 1 < w; ++x) {
      const uint32_t a = y * w + x, b = a + 1, c = a + w, d = c + 1;
      t.insert(t.end(), {a, b, d, a, d, c});
    }
  }
  return t;
}

inline WriterOptions grid_options(const std::string& name, uint32_t w = 8, uint32_t h = 8) {
  WriterOptions o;
  o.name = name;
  o.vertex_count = w * h;
  o.triangles = grid_triangles(w, h);
  return o;
}

// Coordinate i of frame f: an integer below 2^24, so exact in float.
inline float expected_coordinate(uint64_t frame, std::size_t i) {
  return static_cast<float>((frame * 2654435761u + i * 40503u) & 0xFFFFFFu);
}

inline std::vector<float> frame_positions(uint64_t frame, uint32_t vertex_count) {
  std::vector<float> p(std::size_t{vertex_count} * 3);
  for (std::size_t i = 0; i < p.size(); ++i) p[i] = expected_coordinate(frame, i);
  return p;
}

// Index of the first coordinate that does not belong to `frame`, or -1 when all do.
inline long first_mismatch(uint64_t frame, std::span<const float> p) {
  for (std::size_t i = 0; i < p.size(); ++i) {
    if (p[i] != expected_coordinate(frame, i)) return static_cast<long>(i);
  }
  return -1;
}

struct ClientCloser {
  void operator()(mt_client* c) const { mt_client_close(c); }
};
using ClientPtr = std::unique_ptr<mt_client, ClientCloser>;

// Opens `name`; the returned pointer is null on failure and *rc holds the code.
inline ClientPtr open_client(const std::string& name, int* rc = nullptr,
                             std::string* err = nullptr) {
  char buf[512] = {};
  mt_client* c = nullptr;
  const int r = mt_client_open(name.c_str(), &c, buf, sizeof buf);
  if (rc != nullptr) *rc = r;
  if (err != nullptr) *err = buf;
  return ClientPtr(c);
}

// Opens `name` trusting `expected_uid`; as open_client() otherwise.
inline ClientPtr open_client_expecting(const std::string& name, uint32_t expected_uid,
                                       int* rc = nullptr, std::string* err = nullptr) {
  char buf[512] = {};
  mt_client* c = nullptr;
  mt_client_options options;
  mt_client_options_init(&options);
  options.expected_uid = expected_uid;
  const int r = mt_client_open_with(name.c_str(), &options, &c, buf, sizeof buf);
  if (rc != nullptr) *rc = r;
  if (err != nullptr) *err = buf;
  return ClientPtr(c);
}

// The user the multi-user tests act as: nobody.
constexpr uid_t kOtherUid = 65534;
constexpr gid_t kOtherGid = 65534;

// Runs `body` in a child process as user nobody (65534), which then stays alive, keeping what
// `body` opened or locked, until this object is destroyed (SIGKILL). Only root can do this:
// check can_switch_user() first and skip otherwise.
class OtherUserProcess {
 public:
  static bool can_switch_user() { return ::geteuid() == 0; }

  explicit OtherUserProcess(const std::function<bool()>& body) {
    int fds[2];
    if (::pipe(fds) != 0) return;
    pid_ = ::fork();
    if (pid_ == 0) {
      ::close(fds[0]);
      const bool ok = ::setgroups(0, nullptr) == 0 && ::setgid(kOtherGid) == 0 &&
                      ::setuid(kOtherUid) == 0 && body();
      const char byte = ok ? 'y' : 'n';
      (void)!::write(fds[1], &byte, 1);
      for (;;) ::pause();
    }
    ::close(fds[1]);
    char byte = 'n';
    pollfd p{fds[0], POLLIN, 0};
    if (pid_ > 0 && ::poll(&p, 1, 10000) == 1 && ::read(fds[0], &byte, 1) == 1) ok_ = byte == 'y';
    ::close(fds[0]);
  }
  ~OtherUserProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  OtherUserProcess(const OtherUserProcess&) = delete;
  OtherUserProcess& operator=(const OtherUserProcess&) = delete;
  bool ok() const { return ok_; }

 private:
  pid_t pid_ = -1;
  bool ok_ = false;
};

}  // namespace mt::shm::testing
