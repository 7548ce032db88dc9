// What every daemon suite needs, libtorch or not: the test models' paths, unique segment
// names (cleaned up at the end), polling, and child processes.
#pragma once

#include <gtest/gtest.h>
#include <sys/types.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace mt::daemon::testing {

// AddressSanitizer (GCC: -fsanitize=address) slows our code several times and keeps freed
// memory in quarantine: CPU, latency and RSS goals are then checked loosely.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
inline constexpr bool kSanitized = true;
#else
inline constexpr bool kSanitized = false;
#endif

inline const std::string kModels = MT_TEST_MODELS;
inline const std::string kFloatModel = kModels + "/model.pt";
inline const std::string kInt8Model = kModels + "/model_int8.pt";
// What the meshtalkd binary runs (it reads device model files only): model_int8.pt's.
inline const std::string kDeviceModel = kModels + "/model_int8.mtd";

// "/mt-test-daemon-<tag>-<pid>-<n>": unique per test and process; the binary removes what is
// left of this process's segments (and the writers' lock objects) at the end.
std::string unique_segment(const std::string& tag);

// The number after the first (or last) `"key":` in JSON text, or -1 when there is none.
// (Not std::regex: GCC 12 warns inside <regex> under -fsanitize.)
double json_number(const std::string& text, const std::string& key, bool last = false);

// Polls (real time) until `pred` holds; false on timeout.
bool eventually(const std::function<bool()>& pred,
                std::chrono::milliseconds timeout = std::chrono::milliseconds(5000));

// A child process started with posix_spawn (never fork(): OpenBLAS's fork handlers may hang a
// process whose other threads are inside a matrix product, see the report in
// tests/daemon/CMakeLists.txt), its stdout and stderr collected on a thread.
class Child {
 public:
  // `env` entries ("NAME=value") are added to this process's environment.
  static std::unique_ptr<Child> spawn(const std::string& program,
                                      const std::vector<std::string>& args,
                                      const std::vector<std::string>& env = {});
  ~Child();  // SIGKILL and reap if still running
  pid_t pid() const { return pid_; }
  void signal(int signo) const;
  // The exit code (128 + signal when killed); SIGKILL and -1 after `timeout`.
  int wait(std::chrono::milliseconds timeout = std::chrono::milliseconds(30000));
  std::string out() const;
  std::string err() const;
  // Waits until stdout holds `text`; false on timeout or exit.
  bool wait_for_output(const std::string& text, std::chrono::milliseconds timeout) const;

 private:
  Child() = default;
  void collect();
  pid_t pid_ = -1;
  int out_fd_ = -1, err_fd_ = -1;
  bool reaped_ = false;
  int code_ = -1;
  mutable std::mutex mu_;
  std::string out_, err_;
  std::atomic<bool> done_{false};
  std::thread reader_;
};

}  // namespace mt::daemon::testing
