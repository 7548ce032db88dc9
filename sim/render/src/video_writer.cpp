#include "mt/render/video_writer.h"

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/mman.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <vector>

extern char** environ;

namespace mt::render {
namespace {

constexpr int kMaxSize = 8192;

// Runs argv[0] (looked up in PATH) with the given descriptors as stdin, stdout and stderr
// (-1: /dev/null), in its own process group so that a terminal's Ctrl-C reaches only us
// and we decide what becomes of the file. No shell is involved.
Expected<pid_t> spawn(const std::vector<std::string>& argv, int in_fd, int out_fd, int err_fd) {
  posix_spawn_file_actions_t actions;
  posix_spawnattr_t attr;
  posix_spawn_file_actions_init(&actions);
  posix_spawnattr_init(&attr);
  const int fds[3] = {in_fd, out_fd, err_fd};
  for (int target = 0; target < 3; ++target) {
    if (fds[target] >= 0)
      posix_spawn_file_actions_adddup2(&actions, fds[target], target);
    else
      posix_spawn_file_actions_addopen(&actions, target, "/dev/null",
                                       target == 0 ? O_RDONLY : O_WRONLY, 0);
  }
  // The child starts with default SIGPIPE handling and no blocked signals, whatever ours are.
  sigset_t none, def;
  sigemptyset(&none);
  sigemptyset(&def);
  sigaddset(&def, SIGPIPE);
  posix_spawnattr_setsigmask(&attr, &none);
  posix_spawnattr_setsigdefault(&attr, &def);
  posix_spawnattr_setpgroup(&attr, 0);
  posix_spawnattr_setflags(
      &attr,
      static_cast<short>(POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF | POSIX_SPAWN_SETPGROUP));
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  const int rc = posix_spawnp(&pid, argv[0].c_str(), &actions, &attr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attr);
  if (rc == ENOENT || rc == EACCES || rc == ENOEXEC)
    return Error(Errc::kNotFound, "cannot run " + argv[0] + ": " + std::strerror(rc) +
                                      " (is ffmpeg installed? Debian: apt install ffmpeg)");
  if (rc != 0) return errno_error("posix_spawnp", argv[0], rc);
  return pid;
}

// Waits for `pid` (retrying on EINTR) and returns its wait status.
int wait_for(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return -1;
  }
  return status;
}

std::string describe_exit(int status) {
  if (status < 0) return "could not be waited for";
  if (WIFEXITED(status)) return "exited with status " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status))
    return std::string("was killed by signal ") + ::strsignal(WTERMSIG(status));
  return "ended with wait status " + std::to_string(status);
}

bool exited_ok(int status) { return status >= 0 && WIFEXITED(status) && WEXITSTATUS(status) == 0; }

// The whole content of a (memfd) file, or its last `max_bytes` cut at a line start.
std::string read_fd(int fd, std::size_t max_bytes) {
  struct stat st {};
  if (::fstat(fd, &st) != 0 || st.st_size <= 0) return {};
  const auto size = static_cast<std::size_t>(st.st_size);
  const std::size_t start = size > max_bytes ? size - max_bytes : 0;
  std::string text(size - start, '\0');
  const ssize_t n = ::pread(fd, text.data(), text.size(), static_cast<off_t>(start));
  text.resize(n > 0 ? static_cast<std::size_t>(n) : 0);
  if (start > 0) {
    const auto nl = text.find('\n');
    if (nl != std::string::npos) text.erase(0, nl + 1);
  }
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r')) text.pop_back();
  return text;
}

UniqueFd make_memfd(const char* name) { return UniqueFd(::memfd_create(name, MFD_CLOEXEC)); }

}  // namespace

Expected<std::string> resolve_video_encoder(const std::string& ffmpeg, const std::string& codec) {
  UniqueFd out = make_memfd("ffmpeg-encoders");
  if (!out.valid()) return errno_error("memfd_create", "ffmpeg-encoders", errno);
  auto pid = spawn({ffmpeg, "-hide_banner", "-encoders"}, -1, out.get(), -1);
  if (!pid) return pid.error();
  const int status = wait_for(*pid);
  if (!exited_ok(status))
    return Error(Errc::kNotFound,
                 ffmpeg + " -encoders " + describe_exit(status) + ": is this ffmpeg?");
  // Lines look like " V....D libx264   libx264 H.264 / AVC ...": flags, then the name.
  std::istringstream lines(read_fd(out.get(), 1 << 20));
  std::vector<std::string> video;
  for (std::string line; std::getline(lines, line);) {
    std::istringstream words(line);
    std::string flags, name;
    if (words >> flags >> name && flags.size() == 6 && flags[0] == 'V') video.push_back(name);
  }
  const auto has = [&](const std::string& n) {
    return std::find(video.begin(), video.end(), n) != video.end();
  };
  if (codec == "auto") {
    if (has("libx264")) return std::string("libx264");
    if (has("mpeg4")) return std::string("mpeg4");
    return Error(Errc::kNotSupported, ffmpeg + " has neither libx264 nor mpeg4");
  }
  if (!has(codec)) return Error(Errc::kNotSupported, ffmpeg + " has no video encoder " + codec);
  return codec;
}

Expected<std::unique_ptr<VideoWriter>> VideoWriter::open(const std::string& path, int width,
                                                         int height, VideoOptions options) {
  const std::string what = "video " + path;
  if (width <= 0 || height <= 0 || width % 2 != 0 || height % 2 != 0 || width > kMaxSize ||
      height > kMaxSize)
    return Error(Errc::kInvalidArgument,
                 what + ": size " + std::to_string(width) + "x" + std::to_string(height) +
                     " must be even (yuv420p) and within 2.." + std::to_string(kMaxSize));
  if (options.fps < 1 || options.fps > 240)
    return Error(Errc::kInvalidArgument,
                 what + ": frame rate " + std::to_string(options.fps) + " out of range 1..240");
  const std::filesystem::path target(path);
  if (target.filename().empty() || target.stem().empty())
    return Error(Errc::kInvalidArgument, what + ": the path names no file");
  if (!options.audio_path.empty() && ::access(options.audio_path.c_str(), R_OK) != 0)
    return errno_error("access", options.audio_path, errno).context(what + ": audio file");
  auto encoder = resolve_video_encoder(options.ffmpeg, options.codec);
  if (!encoder) return encoder.error().context(what);

  std::unique_ptr<VideoWriter> w(new VideoWriter());
  w->path_ = path;
  w->encoder_ = *encoder;
  w->ffmpeg_ = options.ffmpeg;
  w->width_ = width;
  w->height_ = height;
  // A hidden temporary file beside the output, with the same extension (ffmpeg picks the
  // container from it): DIR/.NAME.tmp-XXXXXX.EXT.
  const std::string ext = target.extension().string();
  std::string temp =
      (target.parent_path() / ("." + target.stem().string() + ".tmp-XXXXXX" + ext)).string();
  UniqueFd temp_fd(::mkstemps(temp.data(), static_cast<int>(ext.size())));
  if (!temp_fd.valid()) return errno_error("mkstemps", temp, errno).context(what);
  w->temp_path_ = temp;  // from here on the destructor removes it
  if (::fchmod(temp_fd.get(), 0644) != 0) return errno_error("fchmod", temp, errno).context(what);
  temp_fd.reset();

  int sv[2];
  if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0)
    return errno_error("socketpair", "AF_UNIX", errno).context(what);
  w->input_.reset(sv[0]);
  UniqueFd child_in(sv[1]);
  w->stderr_ = make_memfd("ffmpeg-stderr");
  if (!w->stderr_.valid()) return errno_error("memfd_create", "ffmpeg-stderr", errno).context(what);

  std::vector<std::string> argv = {options.ffmpeg,
                                   "-hide_banner",
                                   "-loglevel",
                                   "error",
                                   "-y",
                                   "-f",
                                   "rawvideo",
                                   "-pixel_format",
                                   "rgb24",
                                   "-video_size",
                                   std::to_string(width) + "x" + std::to_string(height),
                                   "-framerate",
                                   std::to_string(options.fps),
                                   "-i",
                                   "pipe:0"};
  const bool audio = !options.audio_path.empty();
  if (audio) argv.insert(argv.end(), {"-i", options.audio_path});
  argv.insert(argv.end(), {"-map", "0:v:0"});
  if (audio) argv.insert(argv.end(), {"-map", "1:a:0"});
  argv.insert(argv.end(), {"-c:v", *encoder, "-pix_fmt", "yuv420p"});
  if (*encoder == "libx264")
    argv.insert(argv.end(), {"-preset", "veryfast", "-crf", std::to_string(options.crf)});
  else if (*encoder == "mpeg4")
    argv.insert(argv.end(), {"-q:v", "2"});
  if (audio) argv.insert(argv.end(), {"-c:a", "aac", "-b:a", "160k", "-shortest"});
  if (ext == ".mp4" || ext == ".mov" || ext == ".m4v")
    argv.insert(argv.end(), {"-movflags", "+faststart"});
  argv.push_back(temp);

  auto pid = spawn(argv, child_in.get(), -1, w->stderr_.get());
  if (!pid) return pid.error().context(what);
  w->pid_ = *pid;
  return w;
}

Status VideoWriter::write_frame(const Image& frame) {
  if (done_) return Error(Errc::kClosed, "video " + path_ + ": already finished or failed");
  if (frame.width != width_ || frame.height != height_ ||
      frame.rgb.size() != static_cast<std::size_t>(width_) * height_ * 3)
    return Error(Errc::kInvalidArgument,
                 "video " + path_ + ": frame " + std::to_string(frame.width) + "x" +
                     std::to_string(frame.height) + " does not match the video's " +
                     std::to_string(width_) + "x" + std::to_string(height_));
  std::size_t done = 0;
  while (done < frame.rgb.size()) {
    const ssize_t n =
        ::send(input_.get(), frame.rgb.data() + done, frame.rgb.size() - done, MSG_NOSIGNAL);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      const int err = errno;
      return ffmpeg_failed(std::string("ffmpeg stopped reading frames (") + std::strerror(err) +
                           ")");
    }
    done += static_cast<std::size_t>(n);
  }
  ++frames_;
  return Status::Ok();
}

Status VideoWriter::finish() {
  if (done_) return Error(Errc::kClosed, "video " + path_ + ": already finished or failed");
  if (frames_ == 0) {
    abandon();
    return Error(Errc::kInvalidArgument, "video " + path_ + ": no frames were written");
  }
  input_.reset();  // end of input: ffmpeg flushes and writes the index
  const int status = wait_for(pid_);
  pid_ = -1;
  if (!exited_ok(status)) return ffmpeg_failed("ffmpeg " + describe_exit(status));
  if (::rename(temp_path_.c_str(), path_.c_str()) != 0) {
    Error e = errno_error("rename", temp_path_ + ", " + path_, errno).context("video " + path_);
    abandon();
    return e;
  }
  temp_path_.clear();
  done_ = true;
  return Status::Ok();
}

Error VideoWriter::ffmpeg_failed(const std::string& what) {
  input_.reset();
  std::string how;
  if (pid_ > 0) {
    how = "; ffmpeg " + describe_exit(wait_for(pid_));
    pid_ = -1;
  }
  abandon();
  std::string tail = stderr_.valid() ? read_fd(stderr_.get(), 2000) : std::string();
  std::string message = "video " + path_ + ": " + what + how;
  if (!tail.empty()) message += "; its stderr ends:\n" + tail;
  return Error(Errc::kIo, message);
}

void VideoWriter::abandon() {
  input_.reset();
  if (pid_ > 0) {
    ::kill(pid_, SIGKILL);
    wait_for(pid_);
    pid_ = -1;
  }
  if (!temp_path_.empty()) {
    ::unlink(temp_path_.c_str());
    temp_path_.clear();
  }
  done_ = true;
}

VideoWriter::~VideoWriter() {
  if (!done_) abandon();
}

}  // namespace mt::render
