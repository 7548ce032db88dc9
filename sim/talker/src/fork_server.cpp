#include "fork_server.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <vector>

namespace mt::talker::detail {
namespace {

constexpr uint32_t kReplyMagic = 0x4d54464bu;  // "MTFK"

struct ReplyHeader {
  uint32_t magic;
  uint32_t pad;
  uint64_t size;
};

bool write_all(int fd, const void* data, std::size_t size) {
  const char* p = static_cast<const char*>(data);
  while (size > 0) {
    const ssize_t n = ::write(fd, p, size);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    p += n;
    size -= static_cast<std::size_t>(n);
  }
  return true;
}

[[noreturn]] void run_worker(int fd, const std::string& request, ForkServer::WorkFn work) {
  const std::string reply = work(request);
  const ReplyHeader h{kReplyMagic, 0, reply.size()};
  const bool ok = write_all(fd, &h, sizeof(h)) && write_all(fd, reply.data(), reply.size());
  ::_exit(ok ? 0 : 3);  // no atexit handlers or static destructors of the caller's image
}

[[noreturn]] void run_helper(int sock, ForkServer::PrepareFn prepare, ForkServer::WorkFn work) {
  // Signals are the caller's to handle: the helper ends when the caller's end of the socket
  // closes, whatever way the caller ends.
  for (const int sig : {SIGINT, SIGTERM, SIGHUP, SIGQUIT, SIGPIPE}) ::signal(sig, SIG_IGN);
  ::signal(SIGCHLD, SIG_IGN);  // workers are reaped by the kernel
  sigset_t none;
  sigemptyset(&none);
  ::sigprocmask(SIG_SETMASK, &none, nullptr);
  // Keep no descriptor of the caller's (pipes someone waits to see closed, devices, segments).
  if (sock != 3) {
    ::dup2(sock, 3);
    sock = 3;
  }
  ::close_range(4, ~0u, 0);
  const int null_fd = ::open("/dev/null", O_RDWR);
  if (null_fd >= 0) {
    ::dup2(null_fd, 0);
    ::dup2(null_fd, 1);
    if (null_fd > 3) ::close(null_fd);
  }
  if (prepare != nullptr) prepare();
  std::vector<char> buf(ForkServer::kMaxRequest);
  for (;;) {
    iovec iov{buf.data(), buf.size()};
    alignas(cmsghdr) char control[CMSG_SPACE(sizeof(int))];
    msghdr msg{};
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control;
    msg.msg_controllen = sizeof(control);
    const ssize_t n = ::recvmsg(sock, &msg, MSG_CMSG_CLOEXEC);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) ::_exit(0);  // the caller is gone
    int fd = -1;
    for (cmsghdr* c = CMSG_FIRSTHDR(&msg); c != nullptr; c = CMSG_NXTHDR(&msg, c)) {
      if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_RIGHTS) {
        std::memcpy(&fd, CMSG_DATA(c), sizeof(int));
      }
    }
    if (fd < 0) continue;
    if ((msg.msg_flags & MSG_TRUNC) != 0) {
      ::close(fd);  // the caller reads "ended early"
      continue;
    }
    const pid_t pid = ::fork();
    if (pid == 0) {
      ::close(sock);
      run_worker(fd, std::string(buf.data(), static_cast<std::size_t>(n)), work);
    }
    ::close(fd);  // the worker holds its own copy; fork failed: the caller reads "ended early"
  }
}

Status read_all(int fd, void* data, std::size_t size, const std::string& what,
                const std::string& name) {
  char* p = static_cast<char*>(data);
  while (size > 0) {
    const ssize_t n = ::read(fd, p, size);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) return errno_error("read", what, errno);
    if (n == 0) {
      return Error(Errc::kInternal, what + ": the " + name +
                                        " worker ended before sending its result (it crashed, "
                                        "exited or could not be forked)");
    }
    p += n;
    size -= static_cast<std::size_t>(n);
  }
  return Status::Ok();
}

}  // namespace

Expected<std::unique_ptr<ForkServer>> ForkServer::start(const std::string& name, PrepareFn prepare,
                                                        WorkFn work) {
  const std::string what = "starting the " + name + " helper process";
  int sv[2];
  if (::socketpair(AF_UNIX, SOCK_SEQPACKET | SOCK_CLOEXEC, 0, sv) != 0) {
    return errno_error("socketpair", what, errno);
  }
  const pid_t helper = ::fork();
  if (helper < 0) {
    const int e = errno;
    ::close(sv[0]);
    ::close(sv[1]);
    return errno_error("fork", what, e);
  }
  if (helper == 0) {
    ::close(sv[0]);
    run_helper(sv[1], prepare, work);
  }
  ::close(sv[1]);
  return std::unique_ptr<ForkServer>(new ForkServer(name, sv[0]));
}

Expected<std::string> ForkServer::call(const std::string& request, const std::string& what) const {
  if (request.size() > kMaxRequest) {
    return Error(Errc::kInvalidArgument,
                 what + ": the request is " + std::to_string(request.size()) +
                     " bytes, more than the " + std::to_string(kMaxRequest / 1024) +
                     " KiB one call takes; split the text");
  }
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) return errno_error("pipe2", what, errno);
  UniqueFd rd(fds[0]), wr(fds[1]);
  iovec iov{const_cast<char*>(request.data()), request.size()};
  alignas(cmsghdr) char control[CMSG_SPACE(sizeof(int))] = {};
  msghdr msg{};
  msg.msg_iov = &iov;
  msg.msg_iovlen = 1;
  msg.msg_control = control;
  msg.msg_controllen = sizeof(control);
  cmsghdr* c = CMSG_FIRSTHDR(&msg);
  c->cmsg_level = SOL_SOCKET;
  c->cmsg_type = SCM_RIGHTS;
  c->cmsg_len = CMSG_LEN(sizeof(int));
  const int wfd = wr.get();
  std::memcpy(CMSG_DATA(c), &wfd, sizeof(int));
  ssize_t sent;
  do {
    sent = ::sendmsg(sock_.get(), &msg, MSG_NOSIGNAL);  // one datagram: atomic across threads
  } while (sent < 0 && errno == EINTR);
  if (sent < 0) {
    if (errno == EPIPE || errno == ECONNRESET) {
      return Error(Errc::kInternal, what + ": the " + name_ + " helper process has ended");
    }
    return errno_error("sendmsg", what, errno);
  }
  wr.reset();  // the worker holds the only write end now: EOF when it ends
  ReplyHeader h{};
  MT_RETURN_IF_ERROR(read_all(rd.get(), &h, sizeof(h), what, name_));
  if (h.magic != kReplyMagic || h.size > kMaxReply) {
    return Error(Errc::kCorrupt, what + ": bad reply from the " + name_ + " worker");
  }
  std::string reply(h.size, '\0');
  MT_RETURN_IF_ERROR(read_all(rd.get(), reply.data(), reply.size(), what, name_));
  return reply;
}

}  // namespace mt::talker::detail
