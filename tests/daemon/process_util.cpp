#include "process_util.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>

#include "../support/subprocess.h"
#include "../support/test_segments.h"

extern "C" char** environ;

namespace mt::daemon::testing {

std::string unique_segment(const std::string& tag) {
  static std::atomic<int> counter{0};
  return "/mt-test-daemon-" + tag + "-" + std::to_string(::getpid()) + "-" +
         std::to_string(counter++);
}

double json_number(const std::string& text, const std::string& key, bool last) {
  const std::string needle = "\"" + key + "\":";
  const std::size_t at = last ? text.rfind(needle) : text.find(needle);
  if (at == std::string::npos) return -1;
  const char* p = text.c_str() + at + needle.size();
  char* end = nullptr;
  const double v = std::strtod(p, &end);
  return end == p ? -1 : v;
}

bool eventually(const std::function<bool()>& pred, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!pred()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return true;
}

std::unique_ptr<Child> Child::spawn(const std::string& program,
                                    const std::vector<std::string>& args,
                                    const std::vector<std::string>& env) {
  int out[2], err[2];
  if (::pipe2(out, O_CLOEXEC) != 0 || ::pipe2(err, O_CLOEXEC) != 0) return nullptr;
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, out[1], STDOUT_FILENO);
  posix_spawn_file_actions_adddup2(&fa, err[1], STDERR_FILENO);
  std::vector<std::string> argv_s = mt::testing::command_line(program, args);
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::vector<std::string> env_s;
  for (char** e = environ; *e != nullptr; ++e) env_s.emplace_back(*e);
  env_s.insert(env_s.end(), env.begin(), env.end());
  std::vector<char*> envp;
  for (auto& e : env_s) envp.push_back(e.data());
  envp.push_back(nullptr);
  // The child must not inherit a blocked signal mask from a daemon test.
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sigset_t none;
  sigemptyset(&none);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSIGMASK);
  std::unique_ptr<Child> c(new Child());
  const int rc = ::posix_spawn(&c->pid_, argv[0], &fa, &attr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&fa);
  posix_spawnattr_destroy(&attr);
  ::close(out[1]);
  ::close(err[1]);
  if (rc != 0) {
    ::close(out[0]);
    ::close(err[0]);
    ADD_FAILURE() << "posix_spawn " << program << ": " << std::strerror(rc);
    return nullptr;
  }
  c->out_fd_ = out[0];
  c->err_fd_ = err[0];
  c->reader_ = std::thread([p = c.get()] { p->collect(); });
  return c;
}

void Child::collect() {
  pollfd fds[2] = {{out_fd_, POLLIN, 0}, {err_fd_, POLLIN, 0}};
  int open_fds = 2;
  while (open_fds > 0) {
    mt::testing::read_pipes_once(fds, &open_fds, 100,
                                 [&](int which, const char* data, std::size_t n) {
                                   std::lock_guard lock(mu_);
                                   (which == 0 ? out_ : err_).append(data, n);
                                 });
  }
  done_ = true;
}

Child::~Child() {
  if (!reaped_ && pid_ > 0) {
    ::kill(pid_, SIGKILL);
    (void)wait(std::chrono::milliseconds(5000));
  }
  if (reader_.joinable()) reader_.join();
}

void Child::signal(int signo) const { ::kill(pid_, signo); }

int Child::wait(std::chrono::milliseconds timeout) {
  if (reaped_) return code_;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  int status = 0;
  for (;;) {
    const pid_t r = ::waitpid(pid_, &status, WNOHANG);
    if (r == pid_) break;
    if (std::chrono::steady_clock::now() > deadline) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, &status, 0);
      reaped_ = true;
      code_ = -1;
      if (reader_.joinable()) reader_.join();
      return code_;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  reaped_ = true;
  code_ = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  if (reader_.joinable()) reader_.join();
  return code_;
}

std::string Child::out() const {
  std::lock_guard lock(mu_);
  return out_;
}

std::string Child::err() const {
  std::lock_guard lock(mu_);
  return err_;
}

bool Child::wait_for_output(const std::string& text, std::chrono::milliseconds timeout) const {
  return eventually([&] { return out().find(text) != std::string::npos || done_.load(); },
                    timeout) &&
         out().find(text) != std::string::npos;
}

}  // namespace mt::daemon::testing
