/* meshtalk shared-memory segment layout, ABI version 2 (../shared/DESIGN.md, "Shared-memory
 * segment"). Shared by the writer (mt::shm::Writer, C++) and the reader (libmeshtalk-client,
 * C). Plain C, fixed-width fields, explicit padding.
 *
 *   offset 0                  mt_shm_header (header_size bytes, 256)
 *   topology_offset           triangle_count x 3 uint32 vertex indices, written once
 *   weight_names_offset       (ABI 2, when weight_count > 0) weight_names_size bytes: the
 *                             weight_count names, each NUL-terminated, back to back, written
 *                             once (1..MT_SHM_WEIGHT_NAME_MAX printable ASCII characters each)
 *   slots_offset (64-aligned) slot_count slots of slot_size bytes (64-aligned), each an
 *                             mt_shm_slot followed by vertex_count x 3 float32 positions (mm)
 *                             and then (ABI 2) weight_count float32 weights, in the names'
 *                             order (blendshape weights in [0, 1]: docs/avatars.md)
 *
 * Versions. Any change to a size, an offset or the meaning of a field bumps MT_SHM_ABI_VERSION
 * (the static asserts and tests/shm/shm_layout_test.cpp pin the layout). A reader reads the
 * versions it was built for, MT_SHM_MIN_READ_ABI_VERSION..MT_SHM_ABI_VERSION, and refuses any
 * other (MT_CLIENT_E_VERSION, naming both): a reader of ABI 1 refuses an ABI 2 segment, an ABI
 * 2 reader reads an ABI 1 segment as one without weights. A version only ever adds fields in
 * space that was reserved (zero) before, so that a newer reader can read older segments.
 *   ABI 1  positions only.
 *   ABI 2  weight_count, weight_names_size, weight_names_offset in the header (reserved in
 *          ABI 1); weights after the positions in every slot.
 *
 * Concurrency. One writer; any number of readers, which map the segment read-only and never
 * block the writer. All fields are written before `magic`, which is stored last with release
 * ordering; a reader that loads `magic` with acquire ordering and sees MT_SHM_MAGIC may trust
 * every field marked "immutable" (after validating it against the file size). Fields marked
 * "atomic" are accessed with __atomic builtins / std::atomic_ref only.
 *
 * Frame slots. Frame numbers are strictly increasing; frame f lives in slot f % slot_count.
 * Each slot is a seqlock: `seq` is odd while the writer fills the slot.
 *   writer: store seq+1 (relaxed); release fence; write fields and positions;
 *           store seq+2 (release); store latest_frame = f (release); futex_seq += 1;
 *           FUTEX_WAKE(&futex_seq) (shared, not private: readers are other processes).
 *   reader: f = latest_frame (acquire); s1 = slot.seq (acquire), must be even; copy;
 *           acquire fence; s2 = slot.seq (relaxed); the copy is valid iff s1 == s2 and the
 *           copied frame_number == f (otherwise the writer lapped the reader: retry).
 */
#ifndef MESHTALK_SHM_LAYOUT_H_
#define MESHTALK_SHM_LAYOUT_H_

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#ifdef __cplusplus
#define MT_SHM_STATIC_ASSERT(cond, msg) static_assert(cond, msg)
extern "C" {
#else
#define MT_SHM_STATIC_ASSERT(cond, msg) _Static_assert(cond, msg)
#endif

/* "MTALKSHM" read as a little-endian uint64. */
#define MT_SHM_MAGIC UINT64_C(0x4D48534B4C41544D)
#define MT_SHM_ABI_VERSION 2u
#define MT_SHM_MIN_READ_ABI_VERSION 1u
#define MT_SHM_DEFAULT_NAME "/meshtalk"
/* The name without its leading '/' is at most this long, so that the writer's lock file
 * "<name>.lock" (in its runtime directory) fits NAME_MAX. */
#define MT_SHM_NAME_MAX 250u
#define MT_SHM_ALIGN 64u
#define MT_SHM_MIN_SLOTS 3u
#define MT_SHM_MAX_SLOTS 1024u
#define MT_SHM_DEFAULT_SLOTS 4u
/* Limits both sides enforce, so that every size below fits comfortably in 64 bits. */
#define MT_SHM_MAX_VERTICES (1u << 24)
#define MT_SHM_MAX_TRIANGLES (1u << 26)
#define MT_SHM_MAX_WEIGHTS 1024u
#define MT_SHM_WEIGHT_NAME_MAX 63u
/* latest_frame before the first publish; never a valid frame number. */
#define MT_SHM_NO_FRAME UINT64_MAX

/* mt_shm_header.state */
#define MT_SHM_STATE_INITIALISING 0u
#define MT_SHM_STATE_LIVE 1u
#define MT_SHM_STATE_CLOSED 2u

/* mt_shm_slot.flags */
#define MT_SHM_FLAG_SPEECH 0x1u   /* the model heard speech in this frame's audio */
#define MT_SHM_FLAG_SILENCE 0x2u  /* the audio was silence; the face is at rest */
#define MT_SHM_FLAG_MUTED 0x4u    /* the mute switch (or wear sensor) gated the microphone */
#define MT_SHM_FLAG_DEGRADED 0x8u /* late or lost audio, fallback model, or other trouble */

typedef struct mt_shm_header {
  uint64_t magic;             /* MT_SHM_MAGIC, stored last (release) */
  uint32_t abi_version;       /* immutable: MT_SHM_ABI_VERSION */
  uint32_t header_size;       /* immutable: sizeof(mt_shm_header) */
  uint32_t slot_size;         /* immutable: bytes per slot, multiple of 64 */
  uint32_t slot_count;        /* immutable: MT_SHM_MIN_SLOTS..MT_SHM_MAX_SLOTS */
  uint64_t segment_size;      /* immutable: total bytes, equals the file size */
  uint32_t vertex_count;      /* immutable: V */
  uint32_t triangle_count;    /* immutable: T */
  uint32_t fps_num;           /* immutable: frame rate = fps_num / fps_den */
  uint32_t fps_den;           /* immutable */
  uint64_t topology_offset;   /* immutable: T x 3 uint32 */
  uint64_t slots_offset;      /* immutable: 64-aligned */
  uint64_t writer_generation; /* immutable: random, non-zero, new for every writer start */
  int32_t writer_pid;         /* immutable */
  uint32_t state;             /* atomic: MT_SHM_STATE_* */
  uint64_t latest_frame;      /* atomic: last published frame number, or MT_SHM_NO_FRAME */
  uint32_t futex_seq;         /* atomic: +1 after every publish and at close; futex word */
  uint32_t reserved0;
  /* Statistics (atomic, relaxed; each field on its own, no snapshot across fields). */
  uint64_t frames_published; /* maintained by the writer */
  uint64_t frames_dropped;   /* set by the daemon: frames it could not compute in time */
  uint64_t audio_overruns;   /* set by the daemon: capture overruns since start */
  uint32_t latency_p50_us;   /* set by the daemon: sound-to-publish latency */
  uint32_t latency_p99_us;
  /* ABI 2 (zero in ABI 1): the weights every slot carries after its positions. */
  uint32_t weight_count;        /* immutable: W, 0..MT_SHM_MAX_WEIGHTS */
  uint32_t weight_names_size;   /* immutable: bytes of the names table */
  uint64_t weight_names_offset; /* immutable: the names table, after the topology */
  uint64_t reserved[14];        /* zero; for later fields */
} mt_shm_header;

typedef struct mt_shm_slot {
  uint64_t seq;          /* atomic: seqlock counter, odd while being written */
  uint64_t frame_number; /* strictly increasing across publishes */
  int64_t capture_ns;    /* CLOCK_MONOTONIC ns of the audio the frame was computed from */
  int64_t publish_ns;    /* CLOCK_MONOTONIC ns when the writer published it */
  uint32_t flags;        /* MT_SHM_FLAG_* */
  uint32_t reserved0;
  uint64_t reserved[3];
  /* followed by vertex_count x 3 float32 positions, x y z per vertex */
} mt_shm_slot;

MT_SHM_STATIC_ASSERT(sizeof(mt_shm_header) == 256, "mt_shm_header size is ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, abi_version) == 8, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, segment_size) == 24, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, vertex_count) == 32, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, topology_offset) == 48, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, writer_generation) == 64, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, state) == 76, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, latest_frame) == 80, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, futex_seq) == 88, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, frames_published) == 96, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, latency_p50_us) == 120, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, weight_count) == 128, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, weight_names_size) == 132, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, weight_names_offset) == 136, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_header, reserved) == 144, "ABI");
MT_SHM_STATIC_ASSERT(sizeof(mt_shm_slot) == 64, "mt_shm_slot size is ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_slot, frame_number) == 8, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_slot, capture_ns) == 16, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_slot, publish_ns) == 24, "ABI");
MT_SHM_STATIC_ASSERT(offsetof(mt_shm_slot, flags) == 32, "ABI");

static inline uint64_t mt_shm_align_up(uint64_t n) {
  return (n + (MT_SHM_ALIGN - 1u)) & ~(uint64_t)(MT_SHM_ALIGN - 1u);
}

/* Bytes the writer uses for one slot of V vertices and W weights (V <= MT_SHM_MAX_VERTICES,
 * W <= MT_SHM_MAX_WEIGHTS). */
static inline uint64_t mt_shm_slot_size_for(uint32_t vertex_count, uint32_t weight_count) {
  return mt_shm_align_up(sizeof(mt_shm_slot) +
                         ((uint64_t)vertex_count * 3u + weight_count) * sizeof(float));
}

/* NULL when `name` is a usable segment name ("/meshtalk": a leading '/', no other '/', 1 to
 * MT_SHM_NAME_MAX further characters, none a control character, not "." or ".."); otherwise
 * why it is not. A name may end in ".lock": the writer's lock is not in /dev/shm but in its
 * own runtime directory (mt/shm/writer.h), which holds lock files only, so no segment name can
 * collide with a lock (refusing the suffix instead would leave locks in /dev/shm, where any
 * user may create and hold them). */
static inline const char* mt_shm_name_problem(const char* name) {
  if (name == NULL) return "no name given";
  if (name[0] != '/') return "a segment name must start with '/'";
  size_t len = strlen(name + 1);
  if (len == 0) return "a segment name needs characters after '/'";
  if (len > MT_SHM_NAME_MAX) return "segment name too long (at most 250 characters after '/')";
  if (strchr(name + 1, '/') != NULL) return "a segment name may not contain '/' after the first";
  for (const char* p = name + 1; *p != '\0'; ++p)
    if ((unsigned char)*p < 0x20 || *p == 0x7f)
      return "a segment name may not contain control characters (newline, tab, ...)";
  if (strcmp(name, "/.") == 0 || strcmp(name, "/..") == 0) return "'.' and '..' are not names";
  return NULL;
}

#ifdef __cplusplus
}
#endif

#endif /* MESHTALK_SHM_LAYOUT_H_ */
