// Perspective camera and the presets that frame a face mesh automatically.
//
// Conventions of the face data (../shared/facekit/neutral.obj, checked on the file): a
// right-handed frame in millimetres, +Y up (chin at y ≈ -103, forehead at y ≈ +96 in the
// narrow face), the face looking toward +Z (the nose tip, vertex 4841, is the vertex with the
// largest z), so the subject's left is at +X. Polygons wind counter-clockwise seen from the
// front (their normals point out of the face). FaceAxes holds these; other data can say
// otherwise.
//
// Camera space (where the lights are given): the camera looks down -Z, +Y is up in the
// image and +X to the right. The image's y axis points down.
#pragma once

#include <cmath>
#include <span>

#include "mt/core/error.h"

namespace mt::render {

struct Vec3 {
  float x = 0, y = 0, z = 0;
};
inline Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline Vec3 operator*(float s, Vec3 a) { return {s * a.x, s * a.y, s * a.z}; }
inline float dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
inline Vec3 cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline float length(Vec3 a) { return std::sqrt(dot(a, a)); }
// a / |a|, or (0, 0, 0) for a zero vector.
inline Vec3 normalized(Vec3 a) {
  const float n = length(a);
  return n > 0 ? (1.0f / n) * a : Vec3{};
}

// Axis-aligned bounding box of V×3 positions (x0 y0 z0 x1 ...).
struct Bounds {
  Vec3 min, max;
  Vec3 centre() const { return 0.5f * (min + max); }
  // kInvalidArgument for an empty span or a size that is not a multiple of 3.
  static Expected<Bounds> of(std::span<const float> positions);
};

// Which way the data is up and which way the face looks (see the top of this file).
struct FaceAxes {
  Vec3 up{0, 1, 0};
  Vec3 forward{0, 0, 1};
};

struct Camera {
  Vec3 eye{0, 0, 500};
  Vec3 target{0, 0, 0};
  Vec3 up{0, 1, 0};
  float fov_y_deg = 20.0f;  // vertical field of view
  float near_mm = 1.0f;     // triangles with a vertex nearer than this are not drawn
};

enum class CameraPreset {
  kFront,         // on the face's forward axis
  kThreeQuarter,  // rotated kThreeQuarterYawDeg about the up axis, toward the subject's left
};
constexpr float kThreeQuarterYawDeg = 35.0f;

struct FramingOptions {
  FaceAxes axes;
  float fov_y_deg = 20.0f;
  // Fraction of the image's half-width and half-height that the mesh may fill (0, 1].
  float fill = 0.88f;
};

// A camera that looks at the mesh from `yaw_deg` about `axes.up`, measured from
// `axes.forward` (positive: toward the subject's left, i.e. the viewer's right), aimed at the
// bounding-box centre shifted sideways so that the projected mesh is centred, and as far
// away as needed for every vertex to fit in `fill` of an image whose width / height is
// `aspect`. For a sequence, frame once (e.g. on the first frame) and keep the camera, so that
// the view does not follow the jaw. Errors: kInvalidArgument for empty positions, up
// parallel to forward, a non-positive aspect or a fill or field of view out of range.
Expected<Camera> orbit_camera(std::span<const float> positions, float yaw_deg, float aspect,
                              const FramingOptions& options = {});
// orbit_camera with the preset's yaw (0 or kThreeQuarterYawDeg).
Expected<Camera> frame_camera(std::span<const float> positions, CameraPreset preset, float aspect,
                              const FramingOptions& options = {});

}  // namespace mt::render
