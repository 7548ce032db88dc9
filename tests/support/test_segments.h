// Segments and lock files that tests leave behind: a writer removes its lock file on a clean
// exit and its segment when destroyed, but tests kill writers on purpose. Every test binary
// that names its segments "/mt-test-...-<pid>-..." registers RemoveTestSegments once (see
// kRemoveTestSegments below); at the end it removes this process's segments from /dev/shm and
// their lock files from the writers' lock directory (mt/shm/writer.h).
#pragma once

#include <dirent.h>
#include <gtest/gtest.h>
#include <sys/mman.h>
#include <unistd.h>

#include <string>

#include "mt/shm/writer.h"

namespace mt::testing {

class RemoveTestSegments : public ::testing::Environment {
 public:
  void TearDown() override {
    remove_mine("/dev/shm", [](const std::string& n) { ::shm_unlink(("/" + n).c_str()); });
    const std::string locks = shm::default_lock_directory();
    remove_mine(locks, [&](const std::string& n) { ::unlink((locks + "/" + n).c_str()); });
  }

 private:
  template <typename F>
  static void remove_mine(const std::string& dir_path, F remove) {
    const std::string mine = "-" + std::to_string(::getpid()) + "-";
    DIR* dir = ::opendir(dir_path.c_str());
    if (dir == nullptr) return;
    while (dirent* e = ::readdir(dir)) {
      const std::string n = e->d_name;
      if (n.rfind("mt-test-", 0) == 0 && n.find(mine) != std::string::npos) remove(n);
    }
    ::closedir(dir);
  }
};

// One registration per source file that includes this header; a second one in the same
// binary removes nothing more and costs nothing.
[[maybe_unused]] static ::testing::Environment* const kRemoveTestSegments =
    ::testing::AddGlobalTestEnvironment(new RemoveTestSegments);

}  // namespace mt::testing
