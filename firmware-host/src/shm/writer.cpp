// The meshtalk segment writer. Contract: mt/shm/writer.h; layout: meshtalk/shm_layout.h.
#include "mt/shm/writer.h"

#include <fcntl.h>
#include <grp.h>
#include <linux/futex.h>
#include <pwd.h>
#include <signal.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <charconv>
#include <chrono>
#include <climits>
#include <cstddef>
#include <cstdlib>
#include <cstring>
#include <thread>

#include "mt/core/clock.h"
#include "mt/core/log.h"

namespace mt::shm {

void detail::Unmap::operator()(unsigned char* p) const { ::munmap(p, size); }

namespace {

// Each C call is wrapped once here; a failure names the call and its arguments.

std::string octal(mode_t mode) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0%o", static_cast<unsigned>(mode));
  return buf;
}

Expected<UniqueFd> sys_shm_open(const std::string& name, int flags, const char* flags_text,
                                mode_t mode) {
  const int fd = ::shm_open(name.c_str(), flags | O_CLOEXEC, mode);
  if (fd < 0)
    return errno_error("shm_open", "\"" + name + "\", " + flags_text + ", " + octal(mode), errno);
  return UniqueFd(fd);
}

// true: locked; false: another open file description holds the lock.
Expected<bool> sys_try_flock_exclusive(int fd, const std::string& name) {
  if (::flock(fd, LOCK_EX | LOCK_NB) == 0) return true;
  if (errno == EWOULDBLOCK) return false;
  return errno_error("flock", "\"" + name + "\", LOCK_EX|LOCK_NB", errno);
}

// The pid a lock holder wrote into its lock file, or 0 if unreadable.
long read_lock_pid(int fd) {
  char buf[32] = {};
  const ssize_t n = ::pread(fd, buf, sizeof buf - 1, 0);
  if (n <= 0) return 0;
  long pid = 0;
  std::from_chars(buf, buf + n, pid);
  return pid;
}

// "uid 65534 (nobody)", or "uid 4242" when the user database has no name for it.
std::string describe_uid(uid_t uid) {
  std::string text = "uid " + std::to_string(uid);
  std::vector<char> buf(16384);
  struct passwd entry {};
  struct passwd* found = nullptr;
  if (::getpwuid_r(uid, &entry, buf.data(), buf.size(), &found) == 0 && found != nullptr)
    text += std::string(" (") + found->pw_name + ")";
  return text;
}

Expected<struct stat> sys_fstat(int fd, const std::string& what) {
  struct stat st {};
  if (::fstat(fd, &st) != 0) return errno_error("fstat", "\"" + what + "\"", errno);
  return st;
}

// The path glibc's shm_open() uses for `name` (Linux: /dev/shm/NAME), for lstat() only.
std::string shm_path(const std::string& name) { return "/dev/shm" + name; }

// Refuses `st` (of `what`) unless it belongs to our effective uid; `advice` says what to do.
Status check_ours(const struct stat& st, const std::string& what, const std::string& advice) {
  if (st.st_uid == ::geteuid()) return Status::Ok();
  return Error(Errc::kPermissionDenied, what + " belongs to " + describe_uid(st.st_uid) +
                                            ", not to this writer (" + describe_uid(::geteuid()) +
                                            "): refusing to use or remove it; " + advice);
}

// The lock directory, created 0700 if missing, opened without following a symbolic link and
// checked: ours, and writable by us alone (so nobody else can create a file in it).
Expected<UniqueFd> open_lock_directory(const std::string& dir) {
  if (dir.empty() || dir[0] != '/')
    return Error(Errc::kInvalidArgument, "lock directory \"" + dir + "\" is not an absolute path");
  if (::mkdir(dir.c_str(), 0700) != 0 && errno != EEXIST)
    return errno_error("mkdir", "\"" + dir + "\", 0700", errno);
  UniqueFd fd(::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_NOFOLLOW | O_CLOEXEC));
  if (!fd.valid())
    return errno_error("open", "\"" + dir + "\", O_RDONLY|O_DIRECTORY|O_NOFOLLOW", errno);
  auto st = sys_fstat(fd.get(), dir);
  if (!st) return st.error();
  MT_RETURN_IF_ERROR(check_ours(*st, "lock directory " + dir,
                                "set RUNTIME_DIRECTORY or XDG_RUNTIME_DIR to a directory of "
                                "this user"));
  if ((st->st_mode & (S_IWGRP | S_IWOTH)) != 0)
    return Error(Errc::kPermissionDenied,
                 "lock directory " + dir + " has mode " + octal(st->st_mode & 07777) +
                     ": others could create its lock files; it must be writable by its "
                     "owner only (0700)");
  return fd;
}

// The name's lock file in `dir_fd`, flock()ed. Retries when the file it locked was unlinked
// meanwhile (its previous holder exiting cleanly): a lock on an unlinked file protects nothing.
Expected<UniqueFd> take_name_lock(int dir_fd, const std::string& dir, const std::string& file,
                                  const std::string& segment) {
  const std::string path = dir + "/" + file;
  for (int attempt = 0;; ++attempt) {
    UniqueFd fd(::openat(dir_fd, file.c_str(), O_RDWR | O_CREAT | O_NOFOLLOW | O_CLOEXEC, 0600));
    if (!fd.valid())
      return errno_error("openat", "\"" + path + "\", O_RDWR|O_CREAT|O_NOFOLLOW, 0600", errno);
    auto st = sys_fstat(fd.get(), path);
    if (!st) return st.error();
    MT_RETURN_IF_ERROR(check_ours(*st, "lock file " + path, "remove it as root"));
    auto locked = sys_try_flock_exclusive(fd.get(), path);
    if (!locked) return locked.error();
    if (!*locked) {
      const long pid = read_lock_pid(fd.get());
      return Error(Errc::kBusy, "segment " + segment + " is already published by writer pid " +
                                    (pid > 0 ? std::to_string(pid) : std::string("(unknown)")) +
                                    " (it holds " + path + ")");
    }
    struct stat now {};
    if (::fstatat(dir_fd, file.c_str(), &now, AT_SYMLINK_NOFOLLOW) == 0 &&
        now.st_ino == st->st_ino && now.st_dev == st->st_dev)
      return fd;
    if (attempt >= 100) return Error(Errc::kBusy, "lock file " + path + " keeps being replaced");
  }
}

// Whether a writer holds the segment open as `fd` locked: tries LOCK_EX for a little while,
// since a reader probing for a dead writer holds LOCK_SH for an instant. true: nobody holds
// it (now we do, until fd is closed).
Expected<bool> take_stale_segment(int fd, const std::string& name) {
  for (int attempt = 0;; ++attempt) {
    auto locked = sys_try_flock_exclusive(fd, name);
    if (!locked || *locked || attempt >= 20) return locked;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

int32_t header_pid(int fd) {
  int32_t pid = 0;
  if (::pread(fd, &pid, sizeof pid, offsetof(mt_shm_header, writer_pid)) !=
      static_cast<ssize_t>(sizeof pid))
    return 0;
  return pid;
}

Status sys_ftruncate(int fd, uint64_t size, const std::string& name) {
  if (::ftruncate(fd, static_cast<off_t>(size)) != 0)
    return errno_error("ftruncate", "\"" + name + "\", " + std::to_string(size), errno);
  return Status::Ok();
}

Status sys_pwrite_all(int fd, const std::string& text, const std::string& name) {
  if (::pwrite(fd, text.data(), text.size(), 0) != static_cast<ssize_t>(text.size()))
    return errno_error("pwrite", "\"" + name + "\", " + std::to_string(text.size()) + " bytes",
                       errno);
  return Status::Ok();
}

Status sys_fchmod(int fd, mode_t mode, const std::string& name) {
  if (::fchmod(fd, mode) != 0)
    return errno_error("fchmod", "\"" + name + "\", " + octal(mode), errno);
  return Status::Ok();
}

Status sys_fchown_group(int fd, gid_t gid, const std::string& name) {
  if (::fchown(fd, static_cast<uid_t>(-1), gid) != 0)
    return errno_error("fchown", "\"" + name + "\", -1, " + std::to_string(gid), errno);
  return Status::Ok();
}

// Ok when the name was removed or did not exist.
Status sys_shm_unlink(const std::string& name) {
  if (::shm_unlink(name.c_str()) != 0 && errno != ENOENT)
    return errno_error("shm_unlink", "\"" + name + "\"", errno);
  return Status::Ok();
}

Expected<unsigned char*> sys_mmap_rw(int fd, uint64_t size, const std::string& name) {
  void* p = ::mmap(nullptr, size, PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
  if (p == MAP_FAILED)
    return errno_error("mmap",
                       "NULL, " + std::to_string(size) + ", PROT_READ|PROT_WRITE, " +
                           "MAP_SHARED, \"" + name + "\"",
                       errno);
  return static_cast<unsigned char*>(p);
}

// Never blocks: wakes every reader sleeping on `word`. Shared, not FUTEX_PRIVATE_FLAG: the
// readers are other processes. Failure (only EFAULT, impossible here) is ignored.
void futex_wake_all(uint32_t* word) {
  ::syscall(SYS_futex, word, FUTEX_WAKE, INT_MAX, nullptr, nullptr, 0);
}

Expected<uint64_t> random_generation() {
  uint64_t g = 0;
  while (g == 0) {
    if (::getrandom(&g, sizeof g, 0) != static_cast<ssize_t>(sizeof g))
      return errno_error("getrandom", "8 bytes, 0", errno);
  }
  return g;
}

Expected<gid_t> resolve_group(const std::string& group) {
  unsigned long gid = 0;
  const char* end = group.data() + group.size();
  if (auto [p, ec] = std::from_chars(group.data(), end, gid); ec == std::errc() && p == end) {
    if (gid >= static_cast<unsigned long>(static_cast<gid_t>(-1)))
      return Error(Errc::kInvalidArgument, "group id " + group + " out of range");
    return static_cast<gid_t>(gid);
  }
  const long hint = ::sysconf(_SC_GETGR_R_SIZE_MAX);
  std::vector<char> buf(hint > 0 ? static_cast<std::size_t>(hint) : 16384);
  for (;;) {
    struct group entry {};
    struct group* found = nullptr;
    const int rc = ::getgrnam_r(group.c_str(), &entry, buf.data(), buf.size(), &found);
    if (rc == ERANGE && buf.size() < (1u << 20)) {
      buf.resize(buf.size() * 2);
      continue;
    }
    if (rc != 0) return errno_error("getgrnam_r", "\"" + group + "\"", rc);
    if (found == nullptr) return Error(Errc::kNotFound, "no group named \"" + group + "\"");
    return found->gr_gid;
  }
}

Status validate(const WriterOptions& o) {
  if (const char* problem = mt_shm_name_problem(o.name.c_str()))
    return Error(Errc::kInvalidArgument, "bad segment name \"" + o.name + "\": " + problem);
  if (o.name.find('\0') != std::string::npos)
    return Error(Errc::kInvalidArgument, "segment name contains a NUL byte");
  if (o.vertex_count == 0 || o.vertex_count > MT_SHM_MAX_VERTICES)
    return Error(Errc::kInvalidArgument, "vertex count " + std::to_string(o.vertex_count) +
                                             " out of range (1.." +
                                             std::to_string(MT_SHM_MAX_VERTICES) + ")");
  if (o.triangles.size() % 3 != 0 || o.triangles.size() / 3 > MT_SHM_MAX_TRIANGLES)
    return Error(Errc::kInvalidArgument,
                 std::to_string(o.triangles.size()) +
                     " triangle indices: need a multiple of 3, at most 3 x " +
                     std::to_string(MT_SHM_MAX_TRIANGLES));
  for (std::size_t i = 0; i < o.triangles.size(); ++i) {
    if (o.triangles[i] >= o.vertex_count)
      return Error(Errc::kInvalidArgument, "triangle " + std::to_string(i / 3) + " uses vertex " +
                                               std::to_string(o.triangles[i]) + " of " +
                                               std::to_string(o.vertex_count));
  }
  if (o.fps_num == 0 || o.fps_den == 0)
    return Error(Errc::kInvalidArgument,
                 "frame rate " + std::to_string(o.fps_num) + "/" + std::to_string(o.fps_den));
  if (o.slot_count < MT_SHM_MIN_SLOTS || o.slot_count > MT_SHM_MAX_SLOTS)
    return Error(Errc::kInvalidArgument, "slot count " + std::to_string(o.slot_count) +
                                             " out of range (" + std::to_string(MT_SHM_MIN_SLOTS) +
                                             ".." + std::to_string(MT_SHM_MAX_SLOTS) + ")");
  if (o.weight_names.size() > MT_SHM_MAX_WEIGHTS)
    return Error(Errc::kInvalidArgument, std::to_string(o.weight_names.size()) +
                                             " weights: at most " +
                                             std::to_string(MT_SHM_MAX_WEIGHTS));
  for (const std::string& n : o.weight_names) {
    const bool printable =
        std::all_of(n.begin(), n.end(), [](char c) { return c > 0x20 && c < 0x7f; });
    if (n.empty() || n.size() > MT_SHM_WEIGHT_NAME_MAX || !printable)
      return Error(Errc::kInvalidArgument, "weight name \"" + n + "\": 1 to " +
                                               std::to_string(MT_SHM_WEIGHT_NAME_MAX) +
                                               " printable ASCII characters, no space");
  }
  return Status::Ok();
}

// Removes the segment it names unless dismissed: no half-made segment survives a failure.
class UnlinkGuard {
 public:
  explicit UnlinkGuard(const std::string& name) : name_(name) {}
  ~UnlinkGuard() {
    if (armed_) ::shm_unlink(name_.c_str());
  }
  UnlinkGuard(const UnlinkGuard&) = delete;
  UnlinkGuard& operator=(const UnlinkGuard&) = delete;
  void dismiss() { armed_ = false; }

 private:
  const std::string& name_;
  bool armed_ = true;
};

template <typename T>
std::atomic_ref<T> atomic(T& field) {
  return std::atomic_ref<T>(field);
}

}  // namespace

std::string default_lock_directory() {
  if (const char* runtime = std::getenv("RUNTIME_DIRECTORY");
      runtime != nullptr && *runtime == '/') {
    const std::string list = runtime;  // systemd: several directories are ':'-separated
    return list.substr(0, list.find(':'));
  }
  if (::geteuid() == 0) return "/run/meshtalk";
  if (const char* xdg = std::getenv("XDG_RUNTIME_DIR"); xdg != nullptr && *xdg == '/')
    return std::string(xdg) + "/meshtalk";
  return "/tmp/meshtalk-" + std::to_string(::geteuid());
}

Expected<std::unique_ptr<Writer>> Writer::create(const WriterOptions& o) {
  MT_RETURN_IF_ERROR(validate(o));
  gid_t gid = 0;
  if (!o.group.empty()) {
    auto g = resolve_group(o.group);
    if (!g) return g.error().context("segment " + o.name);
    gid = *g;
  }
  auto fresh_generation = random_generation();
  if (!fresh_generation) return fresh_generation.error();

  // 1. The name's lock, in a directory nobody else can create files in. Held by the kernel
  // for this open file description, so it vanishes with a crashed writer.
  const std::string lock_dir =
      o.lock_directory.empty() ? default_lock_directory() : o.lock_directory;
  auto dir = open_lock_directory(lock_dir);
  if (!dir) return dir.error().context("locking segment " + o.name);
  const std::string lock_file = o.name.substr(1) + ".lock";
  auto lock = take_name_lock(dir->get(), lock_dir, lock_file, o.name);
  if (!lock) return lock.error();
  const std::string lock_path = lock_dir + "/" + lock_file;
  const long previous_pid = read_lock_pid(lock->get());
  MT_RETURN_IF_ERROR(sys_ftruncate(lock->get(), 0, lock_path));
  MT_RETURN_IF_ERROR(sys_pwrite_all(lock->get(), std::to_string(::getpid()) + "\n", lock_path));

  // 2. A segment under this name now: ours and unlocked, it is stale (its writer died); ours
  // and locked, a live writer that resolved another lock directory holds it; anyone else's,
  // it is not ours to use or remove.
  const std::string squat_advice =
      "its owner (or root) must remove " + shm_path(o.name) + ", or choose another name";
  UniqueFd stale(::shm_open(o.name.c_str(), O_RDONLY | O_CLOEXEC, 0));
  if (!stale.valid() && errno != ENOENT) {
    const int e = errno;
    struct stat st {};
    if (e == EACCES && ::lstat(shm_path(o.name).c_str(), &st) == 0)
      MT_RETURN_IF_ERROR(check_ours(st, "segment " + o.name, squat_advice));
    return errno_error("shm_open", "\"" + o.name + "\", O_RDONLY", e);
  }
  if (stale.valid()) {
    auto st = sys_fstat(stale.get(), o.name);
    if (!st) return st.error();
    MT_RETURN_IF_ERROR(check_ours(*st, "segment " + o.name, squat_advice));
    auto free = take_stale_segment(stale.get(), o.name);
    if (!free) return free.error();
    // Locked: a live writer that resolved another lock directory, unless the pid it recorded
    // is gone, and a reader (who may open the segment too) holds a lock on it instead.
    const int32_t stale_pid = header_pid(stale.get());
    if (!*free && !(stale_pid > 0 && ::kill(stale_pid, 0) != 0 && errno == ESRCH))
      return Error(Errc::kBusy, "segment " + o.name +
                                    " is already published by a live writer (pid " +
                                    std::to_string(stale_pid) +
                                    ") that uses another lock directory than " + lock_dir);
    MT_LOG(kWarn) << "replacing stale segment " << o.name << " left by writer pid " << stale_pid
                  << " (lock file pid " << previous_pid << ")"
                  << (*free ? "" : "; another process still holds a lock on it");
    MT_RETURN_IF_ERROR(sys_shm_unlink(o.name));
  }

  // 3. A fresh segment, exclusively ours, locked before anything in it is valid; removed
  // again if anything below fails.
  auto fd = sys_shm_open(o.name, O_RDWR | O_CREAT | O_EXCL, "O_RDWR|O_CREAT|O_EXCL", 0600);
  if (!fd) {  // EEXIST: someone created the name since step 2; say whose it is
    struct stat st {};
    if (::lstat(shm_path(o.name).c_str(), &st) == 0)
      MT_RETURN_IF_ERROR(check_ours(st, "segment " + o.name, squat_advice));
    return fd.error();
  }
  UnlinkGuard guard(o.name);
  auto own = sys_try_flock_exclusive(fd->get(), o.name);
  if (!own) return own.error();
  if (!*own)
    return Error(Errc::kBusy,
                 "segment " + o.name + " was locked by another process as soon as it was created");
  if (!o.group.empty()) MT_RETURN_IF_ERROR(sys_fchown_group(fd->get(), gid, o.name));
  MT_RETURN_IF_ERROR(sys_fchmod(fd->get(), o.group.empty() ? 0600 : 0640, o.name));

  const uint64_t topology_offset = sizeof(mt_shm_header);
  const uint64_t topology_bytes = o.triangles.size() * sizeof(uint32_t);
  std::string names;
  for (const std::string& n : o.weight_names) names += n + '\0';
  const uint64_t names_offset = topology_offset + topology_bytes;
  const uint64_t slots_offset = mt_shm_align_up(names_offset + names.size());
  const auto weight_count = static_cast<uint32_t>(o.weight_names.size());
  const uint64_t slot_size = mt_shm_slot_size_for(o.vertex_count, weight_count);
  const uint64_t size = slots_offset + o.slot_count * slot_size;
  MT_RETURN_IF_ERROR(sys_ftruncate(fd->get(), size, o.name));  // zero-filled
  auto base = sys_mmap_rw(fd->get(), size, o.name);
  if (!base) return base.error();

  std::unique_ptr<Writer> w(new Writer());
  w->map_ = std::unique_ptr<unsigned char, detail::Unmap>(*base, detail::Unmap{size});
  w->name_ = o.name;
  w->size_ = size;
  w->vertex_count_ = o.vertex_count;
  w->weight_count_ = weight_count;
  w->slot_count_ = o.slot_count;
  w->slot_size_ = slot_size;
  w->slots_offset_ = slots_offset;
  w->generation_ = *fresh_generation;

  auto* h = reinterpret_cast<mt_shm_header*>(*base);
  h->abi_version = MT_SHM_ABI_VERSION;
  h->header_size = sizeof(mt_shm_header);
  h->slot_size = static_cast<uint32_t>(slot_size);
  h->slot_count = o.slot_count;
  h->segment_size = size;
  h->vertex_count = o.vertex_count;
  h->triangle_count = static_cast<uint32_t>(o.triangles.size() / 3);
  h->fps_num = o.fps_num;
  h->fps_den = o.fps_den;
  h->topology_offset = topology_offset;
  h->slots_offset = slots_offset;
  h->writer_generation = w->generation_;
  h->writer_pid = static_cast<int32_t>(::getpid());
  h->latest_frame = MT_SHM_NO_FRAME;
  h->weight_count = weight_count;
  h->weight_names_size = static_cast<uint32_t>(names.size());
  h->weight_names_offset = weight_count > 0 ? names_offset : 0;
  if (topology_bytes > 0) std::memcpy(*base + topology_offset, o.triangles.data(), topology_bytes);
  if (!names.empty()) std::memcpy(*base + names_offset, names.data(), names.size());
  atomic(h->state).store(MT_SHM_STATE_LIVE, std::memory_order_relaxed);
  atomic(h->magic).store(MT_SHM_MAGIC, std::memory_order_release);  // last: now readers trust it

  guard.dismiss();
  w->lock_fd_ = std::move(*lock);
  w->lock_path_ = lock_path;
  w->segment_fd_ = std::move(*fd);
  MT_LOG(kInfo) << "publishing " << o.name << ": " << o.vertex_count << " vertices, "
                << h->triangle_count << " triangles, " << weight_count << " weights, "
                << o.slot_count << " slots, " << size << " bytes, mode "
                << (o.group.empty() ? "0600" : "0640 group " + o.group);
  return w;
}

Writer::~Writer() {
  if (!map_) return;
  auto* h = reinterpret_cast<mt_shm_header*>(map_.get());
  atomic(h->state).store(MT_SHM_STATE_CLOSED, std::memory_order_release);
  atomic(h->futex_seq).fetch_add(1, std::memory_order_release);
  futex_wake_all(&h->futex_seq);
  if (Status s = sys_shm_unlink(name_); !s.ok()) {
    MT_LOG(kWarn) << s.error().to_string();
  }
  // The lock file goes while we still hold its lock (a writer that opened it meanwhile sees
  // the unlink once it gets the lock, and retries); only if the path is still our file.
  struct stat mine {};
  struct stat now {};
  if (lock_fd_.valid() && ::fstat(lock_fd_.get(), &mine) == 0 &&
      ::lstat(lock_path_.c_str(), &now) == 0 && mine.st_ino == now.st_ino &&
      mine.st_dev == now.st_dev && ::unlink(lock_path_.c_str()) != 0) {
    MT_LOG(kWarn) << errno_error("unlink", "\"" + lock_path_ + "\"", errno).to_string();
  }
}

Status Writer::publish(const FrameMeta& meta, std::span<const float> positions,
                       std::span<const float> weights) {
  const std::size_t need = static_cast<std::size_t>(vertex_count_) * 3;
  if (positions.size() != need)
    return Error(Errc::kInvalidArgument, "publish to " + name_ + ": got " +
                                             std::to_string(positions.size()) +
                                             " floats, a frame needs " + std::to_string(need));
  if (weights.size() != weight_count_)
    return Error(Errc::kInvalidArgument,
                 "publish to " + name_ + ": got " + std::to_string(weights.size()) +
                     " weights, the segment carries " + std::to_string(weight_count_));
  if (meta.frame_number == MT_SHM_NO_FRAME ||
      (last_frame_ != MT_SHM_NO_FRAME && meta.frame_number <= last_frame_))
    return Error(Errc::kInvalidArgument,
                 "publish to " + name_ + ": frame " + std::to_string(meta.frame_number) +
                     " does not follow frame " + std::to_string(last_frame_));

  unsigned char* slot = map_.get() + slots_offset_ + (meta.frame_number % slot_count_) * slot_size_;
  auto* s = reinterpret_cast<mt_shm_slot*>(slot);
  auto seq = atomic(s->seq);
  const uint64_t before = seq.load(std::memory_order_relaxed);
  seq.store(before + 1, std::memory_order_relaxed);  // odd: being written
  std::atomic_thread_fence(std::memory_order_release);
  atomic(s->frame_number).store(meta.frame_number, std::memory_order_relaxed);
  atomic(s->capture_ns).store(meta.capture_ns, std::memory_order_relaxed);
  atomic(s->publish_ns).store(monotonic_now_ns(), std::memory_order_relaxed);
  atomic(s->flags).store(meta.flags, std::memory_order_relaxed);
  std::memcpy(slot + sizeof(mt_shm_slot), positions.data(), need * sizeof(float));
  if (!weights.empty())
    std::memcpy(slot + sizeof(mt_shm_slot) + need * sizeof(float), weights.data(),
                weights.size() * sizeof(float));
  seq.store(before + 2, std::memory_order_release);  // even: complete

  auto* h = reinterpret_cast<mt_shm_header*>(map_.get());
  atomic(h->latest_frame).store(meta.frame_number, std::memory_order_release);
  atomic(h->frames_published).store(++published_, std::memory_order_relaxed);
  atomic(h->futex_seq).fetch_add(1, std::memory_order_release);
  futex_wake_all(&h->futex_seq);
  last_frame_ = meta.frame_number;
  return Status::Ok();
}

void Writer::set_stats(const WriterStats& stats) {
  auto* h = reinterpret_cast<mt_shm_header*>(map_.get());
  atomic(h->frames_dropped).store(stats.frames_dropped, std::memory_order_relaxed);
  atomic(h->audio_overruns).store(stats.audio_overruns, std::memory_order_relaxed);
  atomic(h->latency_p50_us).store(stats.latency_p50_us, std::memory_order_relaxed);
  atomic(h->latency_p99_us).store(stats.latency_p99_us, std::memory_order_relaxed);
}

}  // namespace mt::shm
