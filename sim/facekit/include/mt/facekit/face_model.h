// The ICT FaceKit morphable face model, face area (DESIGN.md, "Face model and data"), read
// from a face-model folder as ../shared/facekit holds it (its README.md and manifest.json
// describe the files) and validated against that folder's manifest.json.
//
// Units and frame. Positions and offsets are float32 millimetres in the model's head frame,
// right-handed: +x towards the subject's left (the side of the "_L" blendshapes and of
// Multi-PIE landmark 45, the left eye's outer corner), +y up (chin at y ≈ -76 mm, brows at
// y ≈ +52 mm), +z forward, out of the face (nose tip at z ≈ +131 mm). x = 0 is the mid-sagittal
// plane; the origin lies inside the head, about level with the nose tip (which is at
// y ≈ +4 mm, z ≈ +131 mm).
//
// Topology. Triangles are the folder's polygons (quads) split along the diagonal from each
// polygon's first vertex: (a b c d) → (a b c), (a c d); n-gons as a fan from the first vertex.
// The polygons' winding is kept: counter-clockwise seen from outside, so (b-a)×(c-a) points
// out of the face (+z at the nose tip). Indices are 0-based.
//
// Data layout (all contiguous, row-major): neutral() is V×3; identity_basis(k) and
// expression_basis(j) are V×3 offsets from neutral, at coefficient 1.
//   identity face  f = neutral + Σ_k c_k · identity_basis(k),   c_k ~ N(0, 1)
//   posed face     p = f + Σ_j w_j · expression_basis(j),        w_j ∈ [0, 1] (not enforced)
//
// Memory: the two .f32 files are mapped read-only (shared with every other process that loads
// the same folder), not copied; they must not be truncated while a FaceModel uses them.
//
// Thread-safety: a loaded FaceModel is immutable; every const method may be called from any
// number of threads at once. Move-only (the bases are ~17 MB; load it once and share it).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "mt/core/error.h"

namespace mt::facekit {

// Which vertices of the face area a FaceModel keeps.
enum class Topology {
  // Vertices [0, narrow_face.vertices) (6,706) and the polygons whose vertices all lie among
  // them (the manifest's narrow_face.polygons, 6,560: polygons [0, 6560)). The default.
  kNarrow,
  // The whole face area: all vertices (9,409) and polygons (9,230).
  kFull,
};

// "narrow" / "full".
const char* topology_name(Topology topology);
// Inverse of topology_name(); kInvalidArgument naming the text otherwise.
Expected<Topology> parse_topology(std::string_view text);

// Multi-PIE 68-point landmarks: 0-16 jaw line, 17-26 brows, 27-35 nose, 36-47 eye contours
// (37, 38, 40, 41 / 43, 44, 46, 47 the eyelids), 48-59 outer lip contour, 60-67 inner lip contour.
inline constexpr std::size_t kLandmarkCount = 68;
inline constexpr std::size_t kFirstLipLandmark = 48;
inline constexpr std::size_t kFirstInnerLipLandmark = 60;

// Where the face-model folder is. A folder qualifies when it holds manifest.json. In order:
//   1. `explicit_path` (a --facekit flag or a config value) when not empty. It wins: when it
//      does not qualify the result is that error (kNotFound), without falling back.
//   2. The environment variable MT_FACEKIT when set and not empty; same rule.
//   3. ${MT_SOURCE_DIR}/../shared/facekit, the folder beside this source tree (compiled in).
//   4. <folder of /proc/self/exe>/../../../shared/facekit (an executable in build/bin/ or
//      build/tests/ of a tree whose ../shared holds the data).
// Returns the folder as a canonical absolute path. When 3 and 4 fail too: kNotFound, listing
// every place tried and why each failed. Reads the environment; thread-safe unless another
// thread changes it.
Expected<std::string> find_facekit_dir(const std::string& explicit_path);

class FaceModel {
 public:
  // Reads and validates the folder `dir`. Checks, naming the file and the value on failure
  // (kNotFound: a file is missing; kCorrupt: contents disagree with manifest.json or are
  // malformed; kNotSupported: units other than millimetres, dtype other than float32 LE):
  //   manifest.json keys and types; neutral.obj vertex and polygon counts = manifest's, indices
  //   in range, polygons of ≥ 3 distinct vertices; identities.f32 / expressions.f32 byte sizes
  //   = shape × 4, shape[1] = vertices, shape[2] = 3, all values finite; expressions.txt holds
  //   shape[0] unique names; 68 landmark indices, each < the topology's vertex count; for
  //   kNarrow, narrow_face.vertices ≤ vertices and the polygons inside it number exactly
  //   narrow_face.polygons.
  // Takes ~15-40 ms for the shared folder (maps and checks 17 MB, parses a 0.5 MB OBJ), either
  // topology, on a shared 2-core x86 VM with the files in the page cache.
  static Expected<FaceModel> load(const std::string& dir, Topology topology = Topology::kNarrow);

  FaceModel(FaceModel&&) noexcept = default;
  FaceModel& operator=(FaceModel&&) noexcept = default;
  FaceModel(const FaceModel&) = delete;
  FaceModel& operator=(const FaceModel&) = delete;

  const std::string& dir() const { return dir_; }
  Topology topology() const { return topology_; }
  // V: 6,706 (kNarrow) or 9,409 (kFull) for the shared folder.
  uint32_t vertex_count() const { return vertex_count_; }
  // The folder's vertex count (9,409), whatever the topology.
  uint32_t full_vertex_count() const { return full_vertex_count_; }
  // Polygons of this topology, as in neutral.obj.
  uint32_t polygon_count() const { return polygon_count_; }
  // 3 × triangle_count() indices < vertex_count(), see "Topology" above.
  std::span<const uint32_t> triangles() const { return triangles_; }
  uint32_t triangle_count() const { return static_cast<uint32_t>(triangles_.size() / 3); }

  // V×3 neutral positions, mm: exactly the floats written in neutral.obj.
  std::span<const float> neutral() const { return neutral_; }
  uint32_t identity_count() const { return identity_count_; }
  uint32_t expression_count() const { return static_cast<uint32_t>(names_.size()); }
  // V×3 offsets of identity mode k < identity_count() / blendshape j < expression_count().
  std::span<const float> identity_basis(uint32_t k) const;
  std::span<const float> expression_basis(uint32_t j) const;

  // Blendshape names in expressions.f32 order (ARKit style: "jawOpen", "eyeBlink_L", ...).
  const std::vector<std::string>& expression_names() const { return names_; }
  // Index of `name` (exact, case-sensitive); kNotFound naming it otherwise.
  Expected<uint32_t> expression_index(std::string_view name) const;
  // The 68 landmark vertex indices (see kLandmarkCount), all < vertex_count().
  const std::array<uint32_t, kLandmarkCount>& landmarks() const { return landmarks_; }

  // Per-frame composition. Sizes: `identity` has identity_count() coefficients or is empty
  // (the mean face); `weights` has expression_count() weights or is empty (no expression);
  // `out` / `face` have exactly vertex_count() × 3 floats. Anything else: kInvalidArgument,
  // `out` untouched. Zero coefficients cost nothing; no allocation. NaN/inf in the inputs
  // propagate. Memory-bound: each non-zero coefficient streams V×3 floats (80 KiB for the
  // narrow face); measured on a shared 2-core x86 VM, V = 6,706: compose with 100 + 53
  // non-zero 0.35-0.9 ms, apply_expression with 53 non-zero 0.11-0.2 ms, with 9 ≈ 0.02 ms
  // (-O3, SSE2; quiet vs busy machine). Deterministic:
  // compose(c, w) equals apply_expression(identity_face(c), w) bit for bit, and compose({}, {})
  // equals neutral() bit for bit.
  //
  // out = neutral + Σ_k identity[k] · identity_basis(k) + Σ_j weights[j] · expression_basis(j)
  Status compose(std::span<const float> identity, std::span<const float> weights,
                 std::span<float> out) const;
  // out = neutral + Σ_k identity[k] · identity_basis(k). Compute once per subject.
  Status identity_face(std::span<const float> identity, std::span<float> out) const;
  // out = face + Σ_j weights[j] · expression_basis(j). `face` and `out` may be the same span
  // (in place); otherwise they must not overlap.
  Status apply_expression(std::span<const float> face, std::span<const float> weights,
                          std::span<float> out) const;

 private:
  FaceModel() = default;
  friend class FaceModelLoader;

  std::string dir_;
  Topology topology_ = Topology::kNarrow;
  uint32_t vertex_count_ = 0;
  uint32_t full_vertex_count_ = 0;
  uint32_t polygon_count_ = 0;
  uint32_t identity_count_ = 0;
  std::vector<uint32_t> triangles_;
  std::vector<float> neutral_;
  // The .f32 files, mapped read-only (or copied where mapping is impossible): mode k's V×3
  // offsets start at k × basis_stride_ (= full_vertex_count × 3).
  std::shared_ptr<const float> identities_;
  std::shared_ptr<const float> expressions_;
  std::size_t basis_stride_ = 0;
  std::vector<std::string> names_;
  std::array<uint32_t, kLandmarkCount> landmarks_{};
};

}  // namespace mt::facekit
