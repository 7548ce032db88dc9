// mt::shm::Writer: the one writer of a meshtalk shared-memory segment (layout and protocol:
// meshtalk/shm_layout.h; readers: meshtalk/client.h).
//
// Ownership. A Writer owns the segment `name` in /dev/shm for its lifetime, and a lock file
// "<name without '/'>.lock" in its lock directory (WriterOptions::lock_directory), never in
// /dev/shm. Why there: /dev/shm is writable by every user, so a lock beside the segment could
// be pre-created (and held) by anyone, and a lock named "<name>.lock" is itself a valid
// segment name ("/L.lock" is the lock of "/L" and a segment of its own). The lock directory is
// the writer's own (0700, owned by its uid, writable by nobody else), and it holds lock files
// only, so no segment name can ever collide with a lock.
//
// Two locks, each for its own reason (docs/security.md):
//   - the lock file serialises writers starting on the same name: the one holding it may
//     replace a stale segment; it is removed on clean exit (while still held, so a writer
//     that opened it meanwhile notices the unlink and retries; a stale one left by a killed
//     writer is reused);
//   - the segment itself is flock()ed (LOCK_EX) by its writer for its whole life, from before
//     its magic is stored: the kernel drops that lock when the writer dies in any way
//     (SIGKILL included), so a reader that can take LOCK_SH on it knows the writer is gone,
//     and a writer that finds an unlocked segment of its own uid knows it is stale. No pid is
//     trusted for this (pids are reused and differ between pid namespaces). Both descriptors
//     are O_CLOEXEC; a child fork()ed without exec shares them, and so the locks, until it
//     exits.
// The writer never uses a file it did not create: the segment is created with O_EXCL, a
// pre-existing segment of another uid is an error naming that uid and user (and is never
// unlinked), one of our own uid is replaced only when no writer holds its lock (or when
// the process holding it is not the writer whose pid the header records, and that pid is
// gone: a reader may lock it too). The
// destructor marks the segment closed, wakes waiting readers, unlinks it and its lock file;
// readers that still map it keep a valid (closed) mapping.
//
// Threads. create() may run on any thread. publish() and set_stats() must be called from one
// thread at a time (the daemon's publishing thread); they never block, never wait for
// readers and never allocate: publish() copies the frame into the ring and makes one futex
// system call. generation() and name() are safe from any thread.
//
// Errors are values (STYLE.md §7): nothing here throws.
#pragma once

#include <sys/types.h>

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "meshtalk/shm_layout.h"
#include "mt/core/error.h"
#include "mt/core/posix.h"

namespace mt::shm {

struct WriterOptions {
  std::string name = MT_SHM_DEFAULT_NAME;  // "/meshtalk": leading '/', no other '/'
  uint32_t vertex_count = 0;               // V, 1..MT_SHM_MAX_VERTICES
  std::vector<uint32_t> triangles;         // 3 x T indices, each < V; copied into the segment
  uint32_t fps_num = 30;                   // frame rate fps_num / fps_den, both > 0
  uint32_t fps_den = 1;
  uint32_t slot_count = MT_SHM_DEFAULT_SLOTS;  // MT_SHM_MIN_SLOTS..MT_SHM_MAX_SLOTS
  // The weights every frame carries beside its positions (ABI 2), by name: at most
  // MT_SHM_MAX_WEIGHTS, each 1..MT_SHM_WEIGHT_NAME_MAX printable ASCII characters. Empty: none.
  std::vector<std::string> weight_names;
  // Empty: mode 0600, the writer's user only. A group name or numeric gid: mode 0640 and the
  // segment's group set to it, so that members of that group may read.
  std::string group;
  // Where the lock file lives; empty: default_lock_directory(). Created 0700 when missing; an
  // existing one must belong to this uid and be writable by it alone.
  std::string lock_directory;
};

// The writer's runtime directory: $RUNTIME_DIRECTORY (its first entry; systemd sets it from
// the unit's RuntimeDirectory=), else /run/meshtalk for root, else $XDG_RUNTIME_DIR/meshtalk,
// else /tmp/meshtalk-<uid>. Two writers of one uid that resolve different directories are
// still kept apart by the segment's own lock (see above).
std::string default_lock_directory();

struct FrameMeta {
  uint64_t frame_number = 0;  // strictly greater than the previous publish's, < MT_SHM_NO_FRAME
  int64_t capture_ns = 0;     // CLOCK_MONOTONIC ns of the audio this frame was computed from
  uint32_t flags = 0;         // MT_SHM_FLAG_*
};

// The statistics fields the daemon owns (frames_published is counted by publish() itself).
struct WriterStats {
  uint64_t frames_dropped = 0;
  uint64_t audio_overruns = 0;
  uint32_t latency_p50_us = 0;
  uint32_t latency_p99_us = 0;
};

namespace detail {
struct Unmap {
  std::size_t size = 0;
  void operator()(unsigned char* p) const;
};
}  // namespace detail

class Writer {
 public:
  // Validates `options`, takes the name's lock, replaces a stale segment of our own uid left
  // by a writer that died, and creates a fresh one (O_EXCL, mode 0600 or 0640 regardless of
  // umask, flock()ed) whose magic is written last. Errors: kInvalidArgument (options), kBusy
  // (another live writer holds the name: the message names the segment and its pid),
  // kNotFound (unknown group), kPermissionDenied (the segment name or the lock directory
  // belongs to another user: the message names the uid and the user; nothing of theirs is
  // touched), kIo. On failure nothing half-made is left under the name.
  static Expected<std::unique_ptr<Writer>> create(const WriterOptions& options);

  ~Writer();
  Writer(const Writer&) = delete;
  Writer& operator=(const Writer&) = delete;

  // Copies `positions` (exactly 3 x vertex_count floats) and `weights` (exactly one per
  // WriterOptions::weight_names) into slot frame_number % slot_count under the slot's seqlock,
  // makes it the latest frame and wakes waiting readers. kInvalidArgument for a wrong size or a
  // frame number that does not increase; nothing is published then.
  Status publish(const FrameMeta& meta, std::span<const float> positions,
                 std::span<const float> weights = {});

  // Stores the daemon's statistics in the header (each field on its own, relaxed).
  void set_stats(const WriterStats& stats);

  uint64_t generation() const { return generation_; }
  const std::string& name() const { return name_; }
  uint32_t vertex_count() const { return vertex_count_; }
  uint32_t weight_count() const { return weight_count_; }
  uint64_t segment_size() const { return size_; }
  const std::string& lock_path() const { return lock_path_; }

 private:
  Writer() = default;

  std::string name_;
  std::string lock_path_;
  UniqueFd lock_fd_;     // the lock file, flock()ed for the writer's lifetime; released last
  UniqueFd segment_fd_;  // the segment, flock()ed (LOCK_EX) for the writer's lifetime
  std::unique_ptr<unsigned char, detail::Unmap> map_;
  uint64_t size_ = 0;
  uint32_t vertex_count_ = 0;
  uint32_t weight_count_ = 0;
  uint32_t slot_count_ = 0;
  uint64_t slot_size_ = 0;
  uint64_t slots_offset_ = 0;
  uint64_t generation_ = 0;
  uint64_t last_frame_ = MT_SHM_NO_FRAME;
  uint64_t published_ = 0;
};

}  // namespace mt::shm
