/* libmeshtalk-client: the C reader of the meshtalk shared-memory segment.
 * Contract: meshtalk/client.h. Layout and seqlock protocol: meshtalk/shm_layout.h. */
#define _GNU_SOURCE
#include "meshtalk/client.h"

#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <limits.h>
#include <linux/futex.h>
#include <pwd.h>
#include <sched.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/syscall.h>
#include <time.h>
#include <unistd.h>

/* The daemon's user (firmware-host/systemd/meshtalkd.sysusers), trusted by default beside the
 * reader's own uid; build with -DMT_CLIENT_DAEMON_USER='""' to trust the own uid only. Its uid
 * is assigned at install time, so only the name can be known when the library is built. */
#ifndef MT_CLIENT_DAEMON_USER
#define MT_CLIENT_DAEMON_USER "meshtalk"
#endif

enum {
  kErrorLen = 512,
  kMaxReadAttempts = 10000, /* torn reads before giving up with MT_CLIENT_E_BUSY */
  kSpinAttempts = 8,        /* then sched_yield() between attempts */
};
static const int64_t kIdentityCheckNs = 100 * 1000 * 1000; /* how often to look for a new writer */

/* The validated, immutable description of one mapped segment. */
typedef struct segment {
  const unsigned char* base;
  size_t map_size;
  dev_t dev;
  ino_t ino;
  uint32_t vertex_count, triangle_count, slot_count, fps_num, fps_den;
  uint64_t slot_size, slots_offset, generation;
  int32_t writer_pid;
  uint32_t* topology; /* owned copy, indices checked < vertex_count */
  uint32_t weight_count;
  char* weight_names;       /* owned copy of the names table (NUL-terminated names) */
  const char** weight_name; /* weight_count pointers into weight_names */
} segment;

struct mt_client {
  char name[MT_SHM_NAME_MAX + 2];
  uint32_t expected_uid; /* mt_client_options.expected_uid, possibly MT_CLIENT_UID_DEFAULT */
  segment seg;
  uint64_t torn_retries;
  int64_t last_identity_check_ns;
  char error[kErrorLen];
};

static int64_t monotonic_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

/* Formats the message into buf (when not NULL) and returns code. */
static int fail(char* buf, size_t len, int code, const char* fmt, ...)
    __attribute__((format(printf, 4, 5)));
static int fail(char* buf, size_t len, int code, const char* fmt, ...) {
  if (buf != NULL && len > 0) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, len, fmt, ap);
    va_end(ap);
  }
  return code;
}

static int code_from_errno(int err) {
  switch (err) {
    case ENOENT:
      return MT_CLIENT_E_NOENT;
    case EACCES:
    case EPERM:
      return MT_CLIENT_E_ACCESS;
    case ENOMEM:
      return MT_CLIENT_E_NOMEM;
    case EINVAL:
    case ENAMETOOLONG:
      return MT_CLIENT_E_INVALID;
    default:
      return MT_CLIENT_E_IO;
  }
}

/* The one place a failed C call becomes an error: names the call, its arguments and errno. */
static int fail_call(char* buf, size_t len, const char* segment_name, const char* call,
                     const char* args, int err) {
  return fail(buf, len, code_from_errno(err), "segment %s: %s(%s) failed: %s (errno %d)",
              segment_name, call, args, strerror(err), err);
}

static void segment_release(segment* s) {
  if (s->base != NULL) munmap((void*)s->base, s->map_size);
  free(s->topology);
  free(s->weight_names);
  free((void*)s->weight_name);
  memset(s, 0, sizeof *s);
}

/* a + b <= limit without overflow. */
static int fits(uint64_t a, uint64_t b, uint64_t limit) { return a <= limit && b <= limit - a; }

/* Loads the header at `shared` into *h: magic first (acquire, it is stored last), then every
 * other field once (relaxed atomics, so that no compiler may load a field again later). Only
 * the private copy is validated and used: a value forged after this load changes nothing. */
static void load_header(const mt_shm_header* shared, mt_shm_header* h) {
  memset(h, 0, sizeof *h);
  h->magic = __atomic_load_n(&shared->magic, __ATOMIC_ACQUIRE);
  h->abi_version = __atomic_load_n(&shared->abi_version, __ATOMIC_RELAXED);
  h->header_size = __atomic_load_n(&shared->header_size, __ATOMIC_RELAXED);
  h->slot_size = __atomic_load_n(&shared->slot_size, __ATOMIC_RELAXED);
  h->slot_count = __atomic_load_n(&shared->slot_count, __ATOMIC_RELAXED);
  h->segment_size = __atomic_load_n(&shared->segment_size, __ATOMIC_RELAXED);
  h->vertex_count = __atomic_load_n(&shared->vertex_count, __ATOMIC_RELAXED);
  h->triangle_count = __atomic_load_n(&shared->triangle_count, __ATOMIC_RELAXED);
  h->fps_num = __atomic_load_n(&shared->fps_num, __ATOMIC_RELAXED);
  h->fps_den = __atomic_load_n(&shared->fps_den, __ATOMIC_RELAXED);
  h->topology_offset = __atomic_load_n(&shared->topology_offset, __ATOMIC_RELAXED);
  h->slots_offset = __atomic_load_n(&shared->slots_offset, __ATOMIC_RELAXED);
  h->writer_generation = __atomic_load_n(&shared->writer_generation, __ATOMIC_RELAXED);
  h->writer_pid = __atomic_load_n(&shared->writer_pid, __ATOMIC_RELAXED);
  h->state = __atomic_load_n(&shared->state, __ATOMIC_ACQUIRE);
  if (h->abi_version >= 2u) { /* reserved (zero) in ABI 1 */
    h->weight_count = __atomic_load_n(&shared->weight_count, __ATOMIC_RELAXED);
    h->weight_names_size = __atomic_load_n(&shared->weight_names_size, __ATOMIC_RELAXED);
    h->weight_names_offset = __atomic_load_n(&shared->weight_names_offset, __ATOMIC_RELAXED);
  }
}

/* Copies and checks the names table of `h` (validated sizes only): exactly weight_count
 * NUL-terminated names of 1..MT_SHM_WEIGHT_NAME_MAX printable characters filling it. */
static int copy_weight_names(const mt_shm_header* h, const unsigned char* base, const char* name,
                             segment* s, char* err, size_t errlen) {
  const uint32_t w = h->weight_count;
  s->weight_names = malloc((size_t)h->weight_names_size + 1u);
  s->weight_name = malloc((size_t)w * sizeof(char*) + 1u);
  if (s->weight_names == NULL || s->weight_name == NULL)
    return fail(err, errlen, MT_CLIENT_E_NOMEM, "segment %s: no memory for the weight names", name);
  memcpy(s->weight_names, base + h->weight_names_offset, h->weight_names_size);
  s->weight_names[h->weight_names_size] = '\0';
  size_t at = 0;
  for (uint32_t i = 0; i < w; ++i) {
    size_t len = 0;
    while (at + len < h->weight_names_size && s->weight_names[at + len] != '\0') {
      const unsigned char c = (unsigned char)s->weight_names[at + len];
      if (c <= 0x20 || c >= 0x7f)
        return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                    "segment %s: weight name %" PRIu32 " holds a character that is not printable",
                    name, i);
      ++len;
    }
    if (at + len >= h->weight_names_size || len == 0 || len > MT_SHM_WEIGHT_NAME_MAX)
      return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                  "segment %s: weight name %" PRIu32
                  " is empty, too long or not terminated within "
                  "the %" PRIu32 "-byte names table",
                  name, i, h->weight_names_size);
    s->weight_name[i] = s->weight_names + at;
    at += len + 1u;
  }
  if (at != h->weight_names_size)
    return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                "segment %s: the names table holds more than its %" PRIu32 " weight names", name,
                w);
  s->weight_count = w;
  return MT_CLIENT_OK;
}

/* Checks every size and offset of the header copy `h` (load_header() of the segment at
 * `base`) against the file size before any of them is used, then copies and checks the
 * topology. Reads nothing of the header at `base` itself. */
static int validate(const mt_shm_header* h, const unsigned char* base, uint64_t file_size,
                    const char* name, segment* s, char* err, size_t errlen) {
  const uint64_t magic = h->magic;
  if (magic == 0)
    return fail(err, errlen, MT_CLIENT_E_NOT_READY,
                "segment %s is not ready: the writer is still creating it", name);
  if (magic != MT_SHM_MAGIC)
    return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                "segment %s: bad magic 0x%016" PRIx64 " (not a meshtalk segment)", name, magic);
  if (h->abi_version < MT_SHM_MIN_READ_ABI_VERSION || h->abi_version > MT_SHM_ABI_VERSION)
    return fail(err, errlen, MT_CLIENT_E_VERSION,
                "segment %s has ABI version %" PRIu32 ", this library reads versions %u to %u",
                name, h->abi_version, MT_SHM_MIN_READ_ABI_VERSION, MT_SHM_ABI_VERSION);
  if (h->header_size < sizeof(mt_shm_header) || h->header_size > file_size)
    return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                "segment %s: header size %" PRIu32 " out of range (%zu..%" PRIu64 ")", name,
                h->header_size, sizeof(mt_shm_header), file_size);
  if (h->segment_size != file_size)
    return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                "segment %s: header says %" PRIu64 " bytes but the file has %" PRIu64, name,
                h->segment_size, file_size);
  const uint32_t v = h->vertex_count, t = h->triangle_count, k = h->slot_count;
  if (v == 0 || v > MT_SHM_MAX_VERTICES || t > MT_SHM_MAX_TRIANGLES)
    return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                "segment %s: %" PRIu32 " vertices / %" PRIu32 " triangles out of range", name, v,
                t);
  if (k < MT_SHM_MIN_SLOTS || k > MT_SHM_MAX_SLOTS)
    return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                "segment %s: slot count %" PRIu32 " out of range (%u..%u)", name, k,
                MT_SHM_MIN_SLOTS, MT_SHM_MAX_SLOTS);
  if (h->fps_num == 0 || h->fps_den == 0)
    return fail(err, errlen, MT_CLIENT_E_CORRUPT, "segment %s: frame rate %" PRIu32 "/%" PRIu32,
                name, h->fps_num, h->fps_den);
  const uint32_t w = h->weight_count;
  if (w > MT_SHM_MAX_WEIGHTS)
    return fail(err, errlen, MT_CLIENT_E_CORRUPT, "segment %s: %" PRIu32 " weights (at most %u)",
                name, w, MT_SHM_MAX_WEIGHTS);
  const uint64_t min_slot = sizeof(mt_shm_slot) + ((uint64_t)v * 3u + w) * sizeof(float);
  if (h->slot_size < min_slot || h->slot_size % MT_SHM_ALIGN != 0)
    return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                "segment %s: slot size %" PRIu32 " too small for %" PRIu32 " vertices and %" PRIu32
                " weights or not 64-aligned (needs >= %" PRIu64 ")",
                name, h->slot_size, v, w, min_slot);
  const uint64_t topo_bytes = (uint64_t)t * 3u * sizeof(uint32_t);
  if (h->topology_offset < h->header_size || h->topology_offset % sizeof(uint32_t) != 0 ||
      !fits(h->topology_offset, topo_bytes, file_size))
    return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                "segment %s: topology at %" PRIu64 " (+%" PRIu64 " bytes) outside the %" PRIu64
                "-byte file",
                name, h->topology_offset, topo_bytes, file_size);
  uint64_t data_end = h->topology_offset + topo_bytes; /* the topology, then the names */
  if (w > 0) {
    if (h->weight_names_offset < data_end || h->weight_names_size < 2u * w ||
        !fits(h->weight_names_offset, h->weight_names_size, file_size))
      return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                  "segment %s: %" PRIu32 " weight names at %" PRIu64 " (+%" PRIu32
                  " bytes) overlap the topology or run past the %" PRIu64 "-byte file",
                  name, w, h->weight_names_offset, h->weight_names_size, file_size);
    data_end = h->weight_names_offset + h->weight_names_size;
  }
  uint64_t slots_bytes = 0;
  if (__builtin_mul_overflow((uint64_t)k, (uint64_t)h->slot_size, &slots_bytes) ||
      h->slots_offset % MT_SHM_ALIGN != 0 || h->slots_offset < data_end ||
      !fits(h->slots_offset, slots_bytes, file_size))
    return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                "segment %s: %" PRIu32 " slots of %" PRIu32 " bytes at %" PRIu64
                " overlap the topology or the names or run past the %" PRIu64 "-byte file",
                name, k, h->slot_size, h->slots_offset, file_size);

  uint32_t* topo = malloc(topo_bytes > 0 ? (size_t)topo_bytes : 1u);
  if (topo == NULL)
    return fail(err, errlen, MT_CLIENT_E_NOMEM, "segment %s: no memory for the topology", name);
  s->topology = topo; /* freed by the caller's segment_release() on failure */
  memcpy(topo, base + h->topology_offset, (size_t)topo_bytes);
  for (uint64_t i = 0; i < (uint64_t)t * 3u; ++i) {
    if (topo[i] >= v) {
      return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                  "segment %s: triangle %" PRIu64 " uses vertex %" PRIu32 " of %" PRIu32, name,
                  i / 3u, topo[i], v);
    }
  }
  if (w > 0) {
    const int rc = copy_weight_names(h, base, name, s, err, errlen);
    if (rc != MT_CLIENT_OK) return rc;
  }
  s->vertex_count = v;
  s->triangle_count = t;
  s->slot_count = k;
  s->fps_num = h->fps_num;
  s->fps_den = h->fps_den;
  s->slot_size = h->slot_size;
  s->slots_offset = h->slots_offset;
  s->generation = h->writer_generation;
  s->writer_pid = h->writer_pid;
  return MT_CLIENT_OK;
}

/* "uid 65534 (nobody)" into buf. */
static const char* describe_uid(uid_t uid, char* buf, size_t len) {
  char pwbuf[4096];
  struct passwd entry, *found = NULL;
  if (getpwuid_r(uid, &entry, pwbuf, sizeof pwbuf, &found) == 0 && found != NULL)
    snprintf(buf, len, "uid %u (%s)", (unsigned)uid, found->pw_name);
  else
    snprintf(buf, len, "uid %u", (unsigned)uid);
  return buf;
}

/* Refuses a segment that does not belong to the trusted writer, or that others may write
 * (and so forge or truncate): see "Trust" in meshtalk/client.h. */
static int check_owner(const struct stat* st, uint32_t expected, const char* name, char* err,
                       size_t errlen) {
  char owner[300], want[300], daemon[300] = "";
  if (!S_ISREG(st->st_mode))
    return fail(err, errlen, MT_CLIENT_E_OWNER, "segment %s is not a regular file: refused", name);
  int trusted = 0;
  if (expected != MT_CLIENT_UID_DEFAULT) {
    trusted = st->st_uid == (uid_t)expected;
    describe_uid((uid_t)expected, want, sizeof want);
  } else {
    trusted = st->st_uid == geteuid();
    describe_uid(geteuid(), want, sizeof want);
    if (MT_CLIENT_DAEMON_USER[0] != '\0') {
      char pwbuf[4096];
      struct passwd entry, *found = NULL;
      if (getpwnam_r(MT_CLIENT_DAEMON_USER, &entry, pwbuf, sizeof pwbuf, &found) == 0 &&
          found != NULL) {
        trusted = trusted || st->st_uid == found->pw_uid;
        snprintf(daemon, sizeof daemon, " or the daemon's uid %u (%s)", (unsigned)found->pw_uid,
                 MT_CLIENT_DAEMON_USER);
      }
    }
  }
  describe_uid(st->st_uid, owner, sizeof owner);
  if (!trusted)
    return fail(err, errlen, MT_CLIENT_E_OWNER,
                "segment %s belongs to %s, not to the expected writer (%s%s): refused, someone "
                "else may have created it (see mt_client_options.expected_uid)",
                name, owner, want, daemon);
  if ((st->st_mode & (S_IWGRP | S_IWOTH)) != 0)
    return fail(err, errlen, MT_CLIENT_E_OWNER,
                "segment %s has mode 0%o: others may write (forge or truncate) it: refused", name,
                (unsigned)(st->st_mode & 07777));
  return MT_CLIENT_OK;
}

/* MT_CLIENT_OK while a writer holds its exclusive lock on the segment open as `fd`;
 * MT_CLIENT_E_WRITER_GONE when a shared lock can be taken (and is dropped at once). */
static int check_writer_holds_lock(int fd, const char* name, int32_t pid, char* err,
                                   size_t errlen) {
  if (flock(fd, LOCK_SH | LOCK_NB) == 0) {
    flock(fd, LOCK_UN);
    return fail(err, errlen, MT_CLIENT_E_WRITER_GONE,
                "segment %s: its writer (pid %" PRId32
                ") is gone without closing it (killed or crashed): no process holds its lock",
                name, pid);
  }
  if (errno == EWOULDBLOCK) return MT_CLIENT_OK;
  return fail_call(err, errlen, name, "flock", "LOCK_SH|LOCK_NB", errno);
}

/* Opens, maps read-only and validates `name` into *s. */
static int attach(const char* name, uint32_t expected_uid, segment* s, char* err, size_t errlen) {
  memset(s, 0, sizeof *s);
  int fd = shm_open(name, O_RDONLY | O_CLOEXEC, 0);
  if (fd < 0) {
    int e = errno;
    if (e == ENOENT)
      return fail(err, errlen, MT_CLIENT_E_NOENT, "no segment %s: is the daemon running?", name);
    if (e == EACCES)
      return fail(err, errlen, MT_CLIENT_E_ACCESS,
                  "not allowed to read segment %s: it is readable by the daemon's user (and "
                  "its group, if one is configured) only",
                  name);
    return fail_call(err, errlen, name, "shm_open", "O_RDONLY", e);
  }
  struct stat st;
  if (fstat(fd, &st) != 0) {
    int e = errno;
    close(fd);
    return fail_call(err, errlen, name, "fstat", "shm fd", e);
  }
  int owner_rc = check_owner(&st, expected_uid, name, err, errlen);
  if (owner_rc != MT_CLIENT_OK) {
    close(fd);
    return owner_rc;
  }
  const uint64_t size = (uint64_t)st.st_size;
  if (size == 0) {
    close(fd);
    return fail(err, errlen, MT_CLIENT_E_NOT_READY, "segment %s is not ready: it is still empty",
                name);
  }
  if (size < sizeof(mt_shm_header) || size > SIZE_MAX) {
    close(fd);
    return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                "segment %s: the file has %" PRIu64 " bytes, less than the %zu-byte header", name,
                size, sizeof(mt_shm_header));
  }
  void* base = mmap(NULL, (size_t)size, PROT_READ, MAP_SHARED, fd, 0);
  int map_errno = errno;
  if (base == MAP_FAILED) {
    close(fd);
    char args[64];
    snprintf(args, sizeof args, "NULL, %" PRIu64 ", PROT_READ, MAP_SHARED", size);
    return fail_call(err, errlen, name, "mmap", args, map_errno);
  }
  mt_shm_header h;
  load_header((const mt_shm_header*)base, &h);
  int rc = validate(&h, base, size, name, s, err, errlen);
  s->base = base;
  s->map_size = (size_t)size;
  s->dev = st.st_dev;
  s->ino = st.st_ino;
  if (rc == MT_CLIENT_OK && h.state == MT_SHM_STATE_CLOSED)
    rc = fail(err, errlen, MT_CLIENT_E_CLOSED, "segment %s: its writer has closed it", name);
  if (rc == MT_CLIENT_OK) rc = check_writer_holds_lock(fd, name, h.writer_pid, err, errlen);
  close(fd);
  if (rc != MT_CLIENT_OK) segment_release(s);
  return rc;
}

static const mt_shm_header* header(const mt_client* c) {
  return (const mt_shm_header*)(const void*)c->seg.base;
}

/* MT_CLIENT_OK while the name still refers to our segment and the writer has not closed it. */
static int check_identity(mt_client* c) {
  c->last_identity_check_ns = monotonic_ns();
  int fd = shm_open(c->name, O_RDONLY | O_CLOEXEC, 0);
  if (fd < 0) {
    int e = errno;
    if (e == ENOENT)
      return fail(c->error, kErrorLen, MT_CLIENT_E_CLOSED,
                  "segment %s is gone: its writer (pid %" PRId32 ") closed or was removed", c->name,
                  c->seg.writer_pid);
    return fail_call(c->error, kErrorLen, c->name, "shm_open", "O_RDONLY", e);
  }
  struct stat st;
  int rc = fstat(fd, &st);
  int e = errno;
  if (rc != 0) {
    close(fd);
    return fail_call(c->error, kErrorLen, c->name, "fstat", "shm fd", e);
  }
  if (st.st_dev != c->seg.dev || st.st_ino != c->seg.ino)
    rc = fail(c->error, kErrorLen, MT_CLIENT_E_RESTARTED,
              "segment %s was replaced by a new writer: call mt_client_reopen()", c->name);
  else if (__atomic_load_n(&header(c)->state, __ATOMIC_ACQUIRE) != MT_SHM_STATE_LIVE)
    rc = fail(c->error, kErrorLen, MT_CLIENT_E_CLOSED,
              "segment %s: its writer (pid %" PRId32 ") has closed it", c->name, c->seg.writer_pid);
  else
    rc = check_writer_holds_lock(fd, c->name, c->seg.writer_pid, c->error, kErrorLen);
  close(fd);
  return rc;
}

/* Rate-limited check_identity(); always checks once the segment no longer says live. */
static int check_alive(mt_client* c) {
  if (__atomic_load_n(&header(c)->state, __ATOMIC_ACQUIRE) != MT_SHM_STATE_LIVE ||
      monotonic_ns() - c->last_identity_check_ns >= kIdentityCheckNs)
    return check_identity(c);
  return MT_CLIENT_OK;
}

void mt_client_options_init(mt_client_options* options) {
  if (options == NULL) return;
  memset(options, 0, sizeof *options);
  options->struct_size = (uint32_t)sizeof *options;
  options->expected_uid = MT_CLIENT_UID_DEFAULT;
}

/* The caller's options as this library knows them (the version rule in meshtalk/client.h). */
static int read_options(const mt_client_options* given, mt_client_options* out, char* err,
                        size_t errlen) {
  mt_client_options_init(out);
  if (given == NULL) return MT_CLIENT_OK;
  const size_t v1 = offsetof(mt_client_options, expected_uid) + sizeof given->expected_uid;
  if (given->struct_size < v1)
    return fail(err, errlen, MT_CLIENT_E_INVALID,
                "mt_client_options.struct_size %" PRIu32
                " is below the first version's %zu (call mt_client_options_init())",
                given->struct_size, v1);
  const unsigned char* extra = (const unsigned char*)given + sizeof *out;
  for (size_t i = sizeof *out; i < given->struct_size; ++i, ++extra) {
    if (*extra != 0)
      return fail(err, errlen, MT_CLIENT_E_INVALID,
                  "mt_client_options: byte %zu of %" PRIu32
                  " is set, an option this library (which knows %zu bytes) cannot honour",
                  i, given->struct_size, sizeof *out);
  }
  memcpy(out, given, given->struct_size < sizeof *out ? given->struct_size : sizeof *out);
  out->struct_size = (uint32_t)sizeof *out;
  return MT_CLIENT_OK;
}

int mt_client_open_with(const char* name, const mt_client_options* options, mt_client** out,
                        char* err, size_t errlen) {
  if (err != NULL && errlen > 0) err[0] = '\0';
  if (out == NULL) return fail(err, errlen, MT_CLIENT_E_INVALID, "mt_client_open: out is NULL");
  *out = NULL;
  mt_client_options opts;
  int rc = read_options(options, &opts, err, errlen);
  if (rc != MT_CLIENT_OK) return rc;
  const char* problem = mt_shm_name_problem(name);
  if (problem != NULL)
    return fail(err, errlen, MT_CLIENT_E_INVALID, "bad segment name \"%s\": %s",
                name != NULL ? name : "(null)", problem);
  mt_client* c = calloc(1, sizeof *c);
  if (c == NULL) return fail(err, errlen, MT_CLIENT_E_NOMEM, "mt_client_open: out of memory");
  snprintf(c->name, sizeof c->name, "%s", name);
  c->expected_uid = opts.expected_uid;
  rc = attach(name, c->expected_uid, &c->seg, err, errlen);
  if (rc != MT_CLIENT_OK) {
    free(c);
    return rc;
  }
  c->last_identity_check_ns = monotonic_ns();
  *out = c;
  return MT_CLIENT_OK;
}

int mt_client_open(const char* name, mt_client** out, char* err, size_t errlen) {
  return mt_client_open_with(name, NULL, out, err, errlen);
}

int mt_client_check_image(const void* image, size_t size, char* err, size_t errlen) {
  if (err != NULL && errlen > 0) err[0] = '\0';
  const char* name = "(image)";
  if (image == NULL || ((uintptr_t)image % 8u) != 0)
    return fail(err, errlen, MT_CLIENT_E_INVALID,
                "mt_client_check_image: image is NULL or not 8-byte aligned");
  if (size == 0)
    return fail(err, errlen, MT_CLIENT_E_NOT_READY, "segment %s is not ready: it is still empty",
                name);
  if (size < sizeof(mt_shm_header))
    return fail(err, errlen, MT_CLIENT_E_CORRUPT,
                "segment %s: the file has %zu bytes, less than the %zu-byte header", name, size,
                sizeof(mt_shm_header));
  mt_shm_header h;
  load_header((const mt_shm_header*)image, &h);
  segment s;
  memset(&s, 0, sizeof s);
  int rc = validate(&h, image, (uint64_t)size, name, &s, err, errlen);
  if (rc == MT_CLIENT_OK && h.state == MT_SHM_STATE_CLOSED)
    rc = fail(err, errlen, MT_CLIENT_E_CLOSED, "segment %s: its writer has closed it", name);
  segment_release(&s); /* maps nothing here: frees the topology and names copies */
  return rc;
}

int mt_client_reopen(mt_client* c) {
  if (c == NULL) return MT_CLIENT_E_INVALID;
  segment fresh;
  int rc = attach(c->name, c->expected_uid, &fresh, c->error, kErrorLen);
  if (rc != MT_CLIENT_OK) return rc;
  segment_release(&c->seg);
  c->seg = fresh;
  c->last_identity_check_ns = monotonic_ns();
  c->error[0] = '\0';
  return MT_CLIENT_OK;
}

void mt_client_close(mt_client* c) {
  if (c == NULL) return;
  segment_release(&c->seg);
  free(c);
}

const char* mt_client_last_error(const mt_client* c) { return c != NULL ? c->error : ""; }

const char* mt_client_strerror(int code) {
  switch (code) {
    case MT_CLIENT_OK:
      return "ok";
    case MT_CLIENT_E_INVALID:
      return "invalid argument";
    case MT_CLIENT_E_NOENT:
      return "no such segment";
    case MT_CLIENT_E_ACCESS:
      return "permission denied";
    case MT_CLIENT_E_NOT_READY:
      return "segment not ready";
    case MT_CLIENT_E_VERSION:
      return "unsupported ABI version";
    case MT_CLIENT_E_CORRUPT:
      return "corrupt segment";
    case MT_CLIENT_E_CAPACITY:
      return "buffer too small";
    case MT_CLIENT_E_NO_FRAME:
      return "no frame published yet";
    case MT_CLIENT_E_TIMEOUT:
      return "timed out";
    case MT_CLIENT_E_RESTARTED:
      return "writer restarted";
    case MT_CLIENT_E_CLOSED:
      return "writer closed";
    case MT_CLIENT_E_BUSY:
      return "too many torn reads";
    case MT_CLIENT_E_INTERRUPTED:
      return "interrupted";
    case MT_CLIENT_E_IO:
      return "I/O error";
    case MT_CLIENT_E_NOMEM:
      return "out of memory";
    case MT_CLIENT_E_OWNER:
      return "segment not owned by the expected writer";
    case MT_CLIENT_E_WRITER_GONE:
      return "writer gone";
    default:
      return "unknown error";
  }
}

const char* mt_client_name(const mt_client* c) { return c != NULL ? c->name : ""; }
uint32_t mt_client_vertex_count(const mt_client* c) { return c != NULL ? c->seg.vertex_count : 0; }
uint32_t mt_client_triangle_count(const mt_client* c) {
  return c != NULL ? c->seg.triangle_count : 0;
}
uint32_t mt_client_slot_count(const mt_client* c) { return c != NULL ? c->seg.slot_count : 0; }
void mt_client_fps(const mt_client* c, uint32_t* num, uint32_t* den) {
  if (num != NULL) *num = c != NULL ? c->seg.fps_num : 0;
  if (den != NULL) *den = c != NULL ? c->seg.fps_den : 1;
}
uint64_t mt_client_generation(const mt_client* c) { return c != NULL ? c->seg.generation : 0; }
int32_t mt_client_writer_pid(const mt_client* c) { return c != NULL ? c->seg.writer_pid : 0; }
uint32_t mt_client_weight_count(const mt_client* c) { return c != NULL ? c->seg.weight_count : 0; }
const char* mt_client_weight_name(const mt_client* c, uint32_t index) {
  return c != NULL && index < c->seg.weight_count ? c->seg.weight_name[index] : NULL;
}
uint64_t mt_client_torn_retries(const mt_client* c) { return c != NULL ? c->torn_retries : 0; }

int mt_client_copy_topology(mt_client* c, uint32_t* indices, size_t capacity) {
  if (c == NULL) return MT_CLIENT_E_INVALID;
  const size_t need = (size_t)c->seg.triangle_count * 3u;
  if (capacity < need || (indices == NULL && need > 0))
    return fail(c->error, kErrorLen, MT_CLIENT_E_CAPACITY,
                "segment %s: topology needs %zu indices, buffer holds %zu", c->name, need,
                capacity);
  if (need > 0) memcpy(indices, c->seg.topology, need * sizeof(uint32_t));
  return MT_CLIENT_OK;
}

int mt_client_stats_read(const mt_client* c, mt_client_stats* out) {
  if (c == NULL || out == NULL) return MT_CLIENT_E_INVALID;
  const mt_shm_header* h = header(c);
  out->frames_published = __atomic_load_n(&h->frames_published, __ATOMIC_RELAXED);
  out->frames_dropped = __atomic_load_n(&h->frames_dropped, __ATOMIC_RELAXED);
  out->audio_overruns = __atomic_load_n(&h->audio_overruns, __ATOMIC_RELAXED);
  out->latency_p50_us = __atomic_load_n(&h->latency_p50_us, __ATOMIC_RELAXED);
  out->latency_p99_us = __atomic_load_n(&h->latency_p99_us, __ATOMIC_RELAXED);
  return MT_CLIENT_OK;
}

static int check_buffer(mt_client* c, const float* positions, size_t capacity) {
  const size_t need = (size_t)c->seg.vertex_count * 3u;
  if (positions == NULL || capacity < need)
    return fail(c->error, kErrorLen, MT_CLIENT_E_CAPACITY,
                "segment %s: a frame needs %zu floats, buffer holds %zu", c->name, need,
                positions == NULL ? (size_t)0 : capacity);
  return MT_CLIENT_OK;
}

/* mt_client_read_frame()'s buffers: each may be NULL (not read), not both. */
static int check_frame_buffers(mt_client* c, const float* positions, size_t capacity,
                               const float* weights, size_t weight_capacity) {
  if (positions == NULL && weights == NULL)
    return fail(c->error, kErrorLen, MT_CLIENT_E_INVALID,
                "segment %s: neither positions nor weights asked for", c->name);
  if (positions != NULL) {
    const int rc = check_buffer(c, positions, capacity);
    if (rc != MT_CLIENT_OK) return rc;
  }
  if (weights != NULL && weight_capacity < c->seg.weight_count)
    return fail(c->error, kErrorLen, MT_CLIENT_E_CAPACITY,
                "segment %s: a frame has %" PRIu32 " weights, buffer holds %zu", c->name,
                c->seg.weight_count, weight_capacity);
  return MT_CLIENT_OK;
}

/* The seqlock read of shm_layout.h, retried while torn or lapped. Either buffer may be NULL. */
static int read_latest(mt_client* c, float* positions, float* weights, mt_frame_info* info) {
  const mt_shm_header* h = header(c);
  const size_t bytes = (size_t)c->seg.vertex_count * 3u * sizeof(float);
  const size_t weight_bytes = (size_t)c->seg.weight_count * sizeof(float);
  for (int attempt = 0; attempt < kMaxReadAttempts; ++attempt) {
    const uint64_t f = __atomic_load_n(&h->latest_frame, __ATOMIC_ACQUIRE);
    if (f == MT_SHM_NO_FRAME)
      return fail(c->error, kErrorLen, MT_CLIENT_E_NO_FRAME, "segment %s: no frame published yet",
                  c->name);
    const unsigned char* slot =
        c->seg.base + c->seg.slots_offset + (f % c->seg.slot_count) * c->seg.slot_size;
    const mt_shm_slot* s = (const mt_shm_slot*)(const void*)slot;
    const uint64_t s1 = __atomic_load_n(&s->seq, __ATOMIC_ACQUIRE);
    if ((s1 & 1u) == 0) {
      mt_frame_info got;
      got.frame_number = __atomic_load_n(&s->frame_number, __ATOMIC_RELAXED);
      got.capture_ns = __atomic_load_n(&s->capture_ns, __ATOMIC_RELAXED);
      got.publish_ns = __atomic_load_n(&s->publish_ns, __ATOMIC_RELAXED);
      got.flags = __atomic_load_n(&s->flags, __ATOMIC_RELAXED);
      got.reserved = 0;
      if (positions != NULL) memcpy(positions, slot + sizeof(mt_shm_slot), bytes);
      if (weights != NULL && weight_bytes > 0)
        memcpy(weights, slot + sizeof(mt_shm_slot) + bytes, weight_bytes);
      __atomic_thread_fence(__ATOMIC_ACQUIRE);
      const uint64_t s2 = __atomic_load_n(&s->seq, __ATOMIC_RELAXED);
      if (s1 == s2 && got.frame_number == f) {
        if (info != NULL) *info = got;
        return MT_CLIENT_OK;
      }
    }
    ++c->torn_retries;
    if (attempt >= kSpinAttempts) sched_yield();
  }
  return fail(c->error, kErrorLen, MT_CLIENT_E_BUSY,
              "segment %s: no consistent frame after %d torn reads", c->name, kMaxReadAttempts);
}

int mt_client_read_latest(mt_client* c, float* positions, size_t capacity_floats,
                          mt_frame_info* info) {
  if (c == NULL) return MT_CLIENT_E_INVALID;
  int rc = check_buffer(c, positions, capacity_floats);
  if (rc == MT_CLIENT_OK) rc = check_alive(c);
  if (rc == MT_CLIENT_OK) rc = read_latest(c, positions, NULL, info);
  return rc;
}

int mt_client_read_frame(mt_client* c, float* positions, size_t capacity_floats, float* weights,
                         size_t capacity_weights, mt_frame_info* info) {
  if (c == NULL) return MT_CLIENT_E_INVALID;
  int rc = check_frame_buffers(c, positions, capacity_floats, weights, capacity_weights);
  if (rc == MT_CLIENT_OK) rc = check_alive(c);
  if (rc == MT_CLIENT_OK) rc = read_latest(c, positions, weights, info);
  return rc;
}

static int wait_newer(mt_client* c, uint64_t after_frame, int timeout_ms, float* positions,
                      float* weights, mt_frame_info* info);

int mt_client_wait_newer(mt_client* c, uint64_t after_frame, int timeout_ms, float* positions,
                         size_t capacity_floats, mt_frame_info* info) {
  if (c == NULL) return MT_CLIENT_E_INVALID;
  const int rc = check_buffer(c, positions, capacity_floats);
  if (rc != MT_CLIENT_OK) return rc;
  return wait_newer(c, after_frame, timeout_ms, positions, NULL, info);
}

int mt_client_wait_frame(mt_client* c, uint64_t after_frame, int timeout_ms, float* positions,
                         size_t capacity_floats, float* weights, size_t capacity_weights,
                         mt_frame_info* info) {
  if (c == NULL) return MT_CLIENT_E_INVALID;
  const int rc = check_frame_buffers(c, positions, capacity_floats, weights, capacity_weights);
  if (rc != MT_CLIENT_OK) return rc;
  return wait_newer(c, after_frame, timeout_ms, positions, weights, info);
}

static int wait_newer(mt_client* c, uint64_t after_frame, int timeout_ms, float* positions,
                      float* weights, mt_frame_info* info) {
  int rc = MT_CLIENT_OK;
  const mt_shm_header* h = header(c);
  const int64_t start = monotonic_ns();
  const int64_t deadline = timeout_ms < 0 ? INT64_MAX : start + (int64_t)timeout_ms * 1000000;
  for (;;) {
    /* Load the futex word before latest_frame: a publish in between changes the word, and
     * FUTEX_WAIT then returns at once instead of missing the wake-up. */
    const uint32_t word = __atomic_load_n(&h->futex_seq, __ATOMIC_ACQUIRE);
    const uint64_t f = __atomic_load_n(&h->latest_frame, __ATOMIC_ACQUIRE);
    if (f != MT_SHM_NO_FRAME && (after_frame == MT_CLIENT_ANY_FRAME || f > after_frame))
      return read_latest(c, positions, weights, info);
    rc = check_alive(c);
    if (rc != MT_CLIENT_OK) return rc;
    const int64_t now = monotonic_ns();
    if (now >= deadline)
      return fail(c->error, kErrorLen, MT_CLIENT_E_TIMEOUT, "segment %s: no new frame within %d ms",
                  c->name, timeout_ms);
    int64_t slice = deadline - now;
    if (slice > kIdentityCheckNs) slice = kIdentityCheckNs;
    struct timespec ts = {.tv_sec = (time_t)(slice / 1000000000),
                          .tv_nsec = (long)(slice % 1000000000)};
    /* Shared (not FUTEX_PRIVATE) wait: the writer is another process. The kernel only reads
     * the word, so a read-only mapping is fine. */
    if (syscall(SYS_futex, (uint32_t*)&h->futex_seq, FUTEX_WAIT, word, &ts, NULL, 0) != 0 &&
        errno == EINTR)
      return fail(c->error, kErrorLen, MT_CLIENT_E_INTERRUPTED,
                  "segment %s: wait interrupted by a signal", c->name);
  }
}
