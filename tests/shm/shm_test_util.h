// Helpers shared by the shm test suites: unique segment names, a grid mesh, frames whose
// every coordinate is derived from the frame number (so a reader can prove a copy is whole).
#pragma once

#include <dirent.h>
#include <gtest/gtest.h>
#include <sys/mman.h>
#include <unistd.h>

#include <atomic>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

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

// Writers never unlink their "<name>.lock" (see mt/shm/writer.h); the suite removes the lock
// objects of this process's test segments, and any segment a failed test left, at the end.
class RemoveTestSegments : public ::testing::Environment {
 public:
  void TearDown() override {
    const std::string mine = "-" + std::to_string(::getpid()) + "-";
    DIR* dir = ::opendir("/dev/shm");
    if (dir == nullptr) return;
    while (dirent* e = ::readdir(dir)) {
      const std::string n = e->d_name;
      if (n.rfind("mt-test-", 0) == 0 && n.find(mine) != std::string::npos)
        ::shm_unlink(("/" + n).c_str());
    }
    ::closedir(dir);
  }
};
// One per test binary: each includes this header from one source file.
[[maybe_unused]] static ::testing::Environment* const kRemoveTestSegments =
    ::testing::AddGlobalTestEnvironment(new RemoveTestSegments);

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

}  // namespace mt::shm::testing
