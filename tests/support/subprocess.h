// Runs a program as a child process for the command-line tests, collecting what it prints.
// Header-only, POSIX. Not for use from several threads at once on the same Outcome.
#pragma once

#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

#include "mt/core/clock.h"

namespace mt::testing {

// The command that starts `program args...`: itself, or, when the tests were cross-built and
// run under an emulator, the emulator running it. Without binfmt_misc the host cannot exec a
// foreign binary, so scripts/cross-arm64.sh sets MT_TEST_EMULATOR to the emulator's command
// ("/usr/bin/qemu-aarch64 -L SYSROOT": an absolute path, words split at spaces).
inline std::vector<std::string> command_line(const std::string& program,
                                             const std::vector<std::string>& args) {
  std::vector<std::string> argv;
  if (const char* emulator = std::getenv("MT_TEST_EMULATOR"); emulator != nullptr) {
    std::istringstream words(emulator);
    for (std::string w; words >> w;) argv.push_back(w);
  }
  argv.push_back(program);
  argv.insert(argv.end(), args.begin(), args.end());
  return argv;
}

// One poll (up to `poll_ms`) of a child's stdout and stderr pipes, fds[0] and fds[1]: what
// arrived goes to `append(which, data, size)` (0 stdout, 1 stderr); a pipe at its end is
// closed, its fd set to -1 (poll skips it) and *open_fds decremented.
template <typename Append>
void read_pipes_once(pollfd (&fds)[2], int* open_fds, int poll_ms, Append append) {
  if (::poll(fds, 2, poll_ms) <= 0) return;
  for (int i = 0; i < 2; ++i) {
    if (fds[i].fd < 0 || (fds[i].revents & (POLLIN | POLLHUP | POLLERR)) == 0) continue;
    char buf[4096];
    const ssize_t n = ::read(fds[i].fd, buf, sizeof buf);
    if (n <= 0) {
      ::close(fds[i].fd);
      fds[i].fd = -1;
      --*open_fds;
    } else {
      append(i, buf, static_cast<std::size_t>(n));
    }
  }
}

struct Outcome {
  int exit_code = -1;  // 128 + signal when killed
  std::string out, err;
};

// Runs `binary args...`, collecting stdout and stderr; sends SIGINT after `interrupt_after`
// when given; kills the child after `timeout`.
inline Outcome run_program(const std::string& binary, const std::vector<std::string>& args,
                           std::chrono::milliseconds timeout = std::chrono::seconds(120),
                           std::optional<std::chrono::milliseconds> interrupt_after = std::nullopt) {
  // Everything the child needs is made before fork(): other threads of the test (a writer,
  // a second command run with std::async) may hold the allocator's lock at that moment, and
  // the child may then only make async-signal-safe calls until execv.
  const std::vector<std::string> command = command_line(binary, args);
  std::vector<char*> argv;
  for (const auto& a : command) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  int out[2], err[2];
  if (::pipe(out) != 0 || ::pipe(err) != 0) return {};
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::dup2(out[1], STDOUT_FILENO);
    ::dup2(err[1], STDERR_FILENO);
    ::close(out[0]);
    ::close(err[0]);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  ::close(out[1]);
  ::close(err[1]);
  int64_t interrupt_at =
      interrupt_after ? monotonic_now_ns() + interrupt_after->count() * kNsPerMs : INT64_MAX;
  Outcome r;
  pollfd fds[2] = {{out[0], POLLIN, 0}, {err[0], POLLIN, 0}};
  const int64_t deadline = monotonic_now_ns() + timeout.count() * kNsPerMs;
  int open_fds = 2;
  while (open_fds > 0 && monotonic_now_ns() < deadline) {
    if (monotonic_now_ns() >= interrupt_at) {
      ::kill(pid, SIGINT);
      interrupt_at = INT64_MAX;
    }
    read_pipes_once(fds, &open_fds, 10, [&](int which, const char* data, std::size_t n) {
      (which == 0 ? r.out : r.err).append(data, n);
    });
  }
  if (open_fds > 0) ::kill(pid, SIGKILL);
  for (auto& f : fds)
    if (f.fd >= 0) ::close(f.fd);
  int status = 0;
  ::waitpid(pid, &status, 0);
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return r;
}

}  // namespace mt::testing
