/* libmeshtalk-client: the public C API for reading meshtalk face meshes from shared memory.
 *
 * A reader attaches to a segment published by meshtalkd (layout: meshtalk/shm_layout.h),
 * copies the latest mesh out of it, or waits for a newer one. Readers map the segment
 * read-only, never block the writer, and validate every size and offset against the file
 * before trusting it: a malformed segment is refused with a message, never a crash.
 *
 * Threads: an mt_client is not thread-safe; use one per thread, or lock around it. Different
 * clients are independent. No function keeps a pointer to caller memory after it returns.
 * Errors: functions return MT_CLIENT_OK (0) or a negative MT_CLIENT_E_* code;
 * mt_client_last_error() then says what happened, naming the segment.
 * Signals: no function installs signal handlers; a wait interrupted by a signal returns
 * MT_CLIENT_E_INTERRUPTED.
 * Trust (docs/security.md). A reader trusts exactly one writer uid: the segment must belong
 * to it (fstat st_uid, checked at every open and reopen) and be writable by its owner only,
 * otherwise it is refused with MT_CLIENT_E_OWNER, so another local user cannot squat a name
 * and feed forged frames. Every size and offset is then loaded once from the header into a
 * private copy, validated, and only that copy is used. Readers are safe against truncation
 * by others only: no one but the trusted writer's uid (and root) can shrink the file, but if
 * that writer did shrink it after open, reads would fault with SIGBUS, which this library
 * does not catch; meshtalkd never resizes a segment. A trusted writer can also publish any
 * coordinates it likes: the library checks the layout, not the face.
 * Dead writers. A writer holds an exclusive flock() on its segment for its whole life; the
 * kernel drops it however the writer dies. A reader that can take a shared lock on it for an
 * instant knows the writer is gone and says MT_CLIENT_E_WRITER_GONE (at open, and from reads
 * and waits within about 100 ms) instead of waiting for frames that will never come.
 */
#ifndef MESHTALK_CLIENT_H_
#define MESHTALK_CLIENT_H_

#include <stddef.h>
#include <stdint.h>

#include "meshtalk/shm_layout.h"

#if defined(MT_CLIENT_BUILDING)
#define MT_CLIENT_API __attribute__((visibility("default")))
#else
#define MT_CLIENT_API
#endif

#ifdef __cplusplus
extern "C" {
#endif

enum {
  MT_CLIENT_OK = 0,
  MT_CLIENT_E_INVALID = -1,      /* bad argument (NULL pointer, malformed name) */
  MT_CLIENT_E_NOENT = -2,        /* no segment of that name: is the daemon running? */
  MT_CLIENT_E_ACCESS = -3,       /* not allowed to open the segment (mode 0600 / 0640) */
  MT_CLIENT_E_NOT_READY = -4,    /* the writer has not finished creating it; try again */
  MT_CLIENT_E_VERSION = -5,      /* a segment of another ABI version */
  MT_CLIENT_E_CORRUPT = -6,      /* a size, offset or index failed validation */
  MT_CLIENT_E_CAPACITY = -7,     /* the caller's buffer is too small */
  MT_CLIENT_E_NO_FRAME = -8,     /* nothing published yet */
  MT_CLIENT_E_TIMEOUT = -9,      /* no newer frame within the timeout */
  MT_CLIENT_E_RESTARTED = -10,   /* the name now refers to a new writer: mt_client_reopen() */
  MT_CLIENT_E_CLOSED = -11,      /* the writer closed or died and no new one exists yet */
  MT_CLIENT_E_BUSY = -12,        /* no consistent copy after many torn reads; try again */
  MT_CLIENT_E_INTERRUPTED = -13, /* a signal interrupted the wait */
  MT_CLIENT_E_IO = -14,          /* another operating-system failure */
  MT_CLIENT_E_NOMEM = -15,
  MT_CLIENT_E_OWNER = -16,      /* the segment belongs to another uid than the expected writer,
                                   or others may write it: refused (someone may have squatted
                                   the name) */
  MT_CLIENT_E_WRITER_GONE = -17 /* its writer died without closing it (no writer holds its lock);
                                   wait for a new one: mt_client_reopen() */
};

/* mt_client_options.expected_uid: the library's default (below). (uid_t)-1 is never a user. */
#define MT_CLIENT_UID_DEFAULT UINT32_MAX

/* Options of mt_client_open_with(). Versioning: `struct_size` is sizeof(mt_client_options) as
 * the caller compiled it (mt_client_options_init() sets it). Fields are only ever appended;
 * the library reads the fields that struct_size covers, takes its defaults for the rest, and
 * refuses (MT_CLIENT_E_INVALID) a struct_size below the first version's (8 bytes) or a larger
 * struct than it knows whose extra bytes are not all zero (options it cannot honour). */
typedef struct mt_client_options {
  uint32_t struct_size;
  /* The uid the segment must belong to. MT_CLIENT_UID_DEFAULT: this process's effective uid,
   * or the daemon's user when the library was built with one (MT_CLIENT_DAEMON_USER, default
   * "meshtalk", looked up at open: the user meshtalkd.sysusers creates) and it exists. */
  uint32_t expected_uid;
} mt_client_options;

/* Fills *options with the defaults and the struct_size of this header. */
MT_CLIENT_API void mt_client_options_init(mt_client_options* options);

/* Pass as `after_frame` to mt_client_wait_newer() to wait for any frame at all. */
#define MT_CLIENT_ANY_FRAME MT_SHM_NO_FRAME

typedef struct mt_client mt_client;

typedef struct mt_frame_info {
  uint64_t frame_number;
  int64_t capture_ns; /* CLOCK_MONOTONIC ns; compare with clock_gettime(CLOCK_MONOTONIC) */
  int64_t publish_ns; /* CLOCK_MONOTONIC ns */
  uint32_t flags;     /* MT_SHM_FLAG_* */
  uint32_t reserved;
} mt_frame_info;

typedef struct mt_client_stats {
  uint64_t frames_published;
  uint64_t frames_dropped;
  uint64_t audio_overruns;
  uint32_t latency_p50_us;
  uint32_t latency_p99_us;
} mt_client_stats;

/* Opens the segment `name` ("/meshtalk") read-only and validates it. On success stores a new
 * client in *out (the caller owns it: mt_client_close()). On failure *out is NULL and, when
 * `err` is not NULL, a NUL-terminated message of at most errlen bytes is written to err. */
MT_CLIENT_API int mt_client_open(const char* name, mt_client** out, char* err, size_t errlen);

/* mt_client_open() with options (NULL: the defaults). The client keeps a copy for reopens. */
MT_CLIENT_API int mt_client_open_with(const char* name, const mt_client_options* options,
                                      mt_client** out, char* err, size_t errlen);

/* Validates a segment image in memory (`size` bytes, as a reader would find the file: header,
 * sizes, offsets, topology) exactly as mt_client_open() does after mapping it, without owner or
 * writer checks. MT_CLIENT_OK or the code mt_client_open() would return; the message goes to
 * err as for mt_client_open(). For tools and fuzzing; `image` must be 8-byte aligned. */
MT_CLIENT_API int mt_client_check_image(const void* image, size_t size, char* err, size_t errlen);

/* After MT_CLIENT_E_RESTARTED, MT_CLIENT_E_CLOSED or MT_CLIENT_E_WRITER_GONE: attaches to whatever
 * segment the name refers to now. On failure the client keeps its old mapping and returns the open
 * error. */
MT_CLIENT_API int mt_client_reopen(mt_client* client);

/* Unmaps and frees. NULL is allowed. */
MT_CLIENT_API void mt_client_close(mt_client* client);

/* The message for the last failed call on `client` ("" if none). Valid until the next call. */
MT_CLIENT_API const char* mt_client_last_error(const mt_client* client);

/* A short static description of a code. */
MT_CLIENT_API const char* mt_client_strerror(int code);

/* Properties of the attached segment (fixed until mt_client_reopen()). */
MT_CLIENT_API const char* mt_client_name(const mt_client* client);
MT_CLIENT_API uint32_t mt_client_vertex_count(const mt_client* client);
MT_CLIENT_API uint32_t mt_client_triangle_count(const mt_client* client);
MT_CLIENT_API uint32_t mt_client_slot_count(const mt_client* client);
MT_CLIENT_API void mt_client_fps(const mt_client* client, uint32_t* num, uint32_t* den);
MT_CLIENT_API uint64_t mt_client_generation(const mt_client* client);
MT_CLIENT_API int32_t mt_client_writer_pid(const mt_client* client);
/* The weights each frame carries beside its positions (blendshape weights, docs/avatars.md;
 * 0 for a segment without: an ABI 1 writer, or a daemon without expression shapes), and the
 * name of weight `index` ("jawOpen", ...; NULL out of range), valid until mt_client_reopen()
 * or mt_client_close(). */
MT_CLIENT_API uint32_t mt_client_weight_count(const mt_client* client);
MT_CLIENT_API const char* mt_client_weight_name(const mt_client* client, uint32_t index);

/* Copies the 3 x triangle_count vertex indices (already checked < vertex_count) into
 * `indices`, which holds `capacity` uint32 values. */
MT_CLIENT_API int mt_client_copy_topology(mt_client* client, uint32_t* indices, size_t capacity);

/* Copies the latest frame: 3 x vertex_count floats into `positions` (capacity in floats) and,
 * when `info` is not NULL, its metadata. Retries torn reads (each retry is counted, see
 * mt_client_torn_retries()). Never blocks on the writer; returns MT_CLIENT_E_NO_FRAME before
 * the first publish, MT_CLIENT_E_RESTARTED / MT_CLIENT_E_CLOSED / MT_CLIENT_E_WRITER_GONE when
 * the writer went away (checked on every call when the segment says closed, otherwise at most
 * every 100 ms). */
MT_CLIENT_API int mt_client_read_latest(mt_client* client, float* positions, size_t capacity_floats,
                                        mt_frame_info* info);

/* Waits until a frame newer than `after_frame` (or any frame, MT_CLIENT_ANY_FRAME) is
 * published, then reads the latest as mt_client_read_latest(). timeout_ms < 0 waits without
 * limit, 0 only polls. Sleeps on a futex in the segment; returns MT_CLIENT_E_TIMEOUT,
 * MT_CLIENT_E_INTERRUPTED, or MT_CLIENT_E_RESTARTED / MT_CLIENT_E_CLOSED, or
 * MT_CLIENT_E_WRITER_GONE (a writer that died without closing: noticed within about 100 ms,
 * never reported as a timeout). */
MT_CLIENT_API int mt_client_wait_newer(mt_client* client, uint64_t after_frame, int timeout_ms,
                                       float* positions, size_t capacity_floats,
                                       mt_frame_info* info);

/* mt_client_read_latest() and mt_client_wait_newer() with the frame's weights too, from the
 * same consistent copy: `weights` receives mt_client_weight_count() floats (capacity_weights
 * at least that). Either `positions` or `weights` may be NULL (not read; its capacity is then
 * ignored), not both (MT_CLIENT_E_INVALID): an avatar that only wants the weights copies 53
 * floats, not the mesh. */
MT_CLIENT_API int mt_client_read_frame(mt_client* client, float* positions, size_t capacity_floats,
                                       float* weights, size_t capacity_weights,
                                       mt_frame_info* info);
MT_CLIENT_API int mt_client_wait_frame(mt_client* client, uint64_t after_frame, int timeout_ms,
                                       float* positions, size_t capacity_floats, float* weights,
                                       size_t capacity_weights, mt_frame_info* info);

/* Torn or lapped reads retried since open (kept across mt_client_reopen()). */
MT_CLIENT_API uint64_t mt_client_torn_retries(const mt_client* client);

/* The writer's statistics fields (each read on its own; not one snapshot). */
MT_CLIENT_API int mt_client_stats_read(const mt_client* client, mt_client_stats* out);

#ifdef __cplusplus
}
#endif

#endif /* MESHTALK_CLIENT_H_ */
