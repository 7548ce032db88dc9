// Per-vertex region masks derived from the model's own blendshapes (not painted by hand), and
// the lip vertex set for the lip error (MeshTalk, Richard et al. 2021, Sec. 4: lip vertex
// error = the largest L2 error over the lip vertices per frame, averaged over frames).
//
// Rule (compute_region_masks). Let d_j(v) = |expression_basis(j)[v]| (mm) and
// s_j = 99th percentile of d_j over the topology's vertices (a robust maximum, immune to a few
// spikes). The relative motion of vertex v under shape j is r_j(v) = d_j(v) / s_j: 1 where the
// shape acts fully, whatever its amplitude (jawOpen moves the chin 40 mm, eyeWide a lid 3 mm).
// For a group G of shapes:
//   m_G(v) = max_{j∈G} r_j(v)
//   g_G(v) = smoothstep(kMaskLow, kMaskHigh, m_G(v))   (0 below 5 %, 1 above 20 %, C¹ between)
//   then kMaskSmoothIterations passes of w ← ½ w + ½ mean(w over the 1-ring neighbours), on
//   the triangle mesh; the result stays in [0, 1].
// Groups, by blendshape name prefix:
//   mouth      jaw*, mouth*                      (jawOpen, mouthClose, mouthFunnel, ...)
//   eyelids    eyeBlink*
//   upper_face brow*, eye*  (brows, blink, squint, wide, look*), times (1 - mouth): the
//              vertices moved by upper-face shapes but not by the mouth and jaw shapes.
// On the shared model: mouth ≈ 1 at every lip landmark 48-67 and 0 at the brows 17-26;
// eyelids ≥ 0.5 at 37, 38, 40, 41, 43, 44, 46, 47 and 0 at the lips; upper_face 0 at the lips.
//
// Lip vertex set. Landmarks 48-67 (the outer and inner lip contours), plus every vertex within
// kLipContourMm of the contour polylines (48→…→59→48 and 60→…→67→60, on the neutral face)
// whose relative motion under mouthClose, mouthFunnel or mouthPucker reaches kLipMotion
// (r_j(v) ≥ 0.5): the lips themselves, not the skin around them. Sorted, unique.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include "mt/core/error.h"
#include "mt/facekit/face_model.h"

namespace mt::facekit {

inline constexpr float kMaskLow = 0.05f;
inline constexpr float kMaskHigh = 0.20f;
inline constexpr int kMaskSmoothIterations = 2;
inline constexpr float kLipContourMm = 3.0f;
inline constexpr float kLipMotion = 0.5f;

struct RegionMasks {
  std::vector<float> mouth;            // V weights in [0, 1]
  std::vector<float> eyelids;          // V weights in [0, 1]
  std::vector<float> upper_face;       // V weights in [0, 1]
  std::vector<uint32_t> lip_vertices;  // sorted, unique, each < V
  uint32_t vertex_count() const { return static_cast<uint32_t>(mouth.size()); }
};

// The masks of `model`'s topology, by the rule above. kNotSupported when a group has no shape
// in the model (say, no eyeBlink*) or mouthClose, mouthFunnel and mouthPucker are all absent.
// Deterministic; ~ms.
Expected<RegionMasks> compute_region_masks(const FaceModel& model);

// JSON form (the dataset's masks.json, the model file's meta):
//   {"format": "meshtalk-region-masks", "version": 1, "vertex_count": V,
//    "rule": "<one line>", "mouth": [V floats], "eyelids": [...], "upper_face": [...],
//    "lip_vertices": [indices]}
// Floats are written so that they read back bit for bit.
std::string masks_to_json(const RegionMasks& masks);
// Parses and checks that form: known format and version, three arrays of vertex_count values
// in [0, 1], lip indices < vertex_count. kCorrupt / kNotSupported naming `origin` and the key.
Expected<RegionMasks> masks_from_json(std::string_view json, const std::string& origin = "masks");

Status write_masks_json(const std::string& path, const RegionMasks& masks);
Expected<RegionMasks> read_masks_json(const std::string& path);

}  // namespace mt::facekit
