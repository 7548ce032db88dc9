#include "mt/render/camera.h"

#include <algorithm>
#include <numbers>
#include <string>

namespace mt::render {

Expected<Bounds> Bounds::of(std::span<const float> positions) {
  if (positions.empty() || positions.size() % 3 != 0)
    return Error(Errc::kInvalidArgument,
                 "bounds of " + std::to_string(positions.size()) +
                     " floats: need a non-empty multiple of 3 (x y z per vertex)");
  Bounds b{{positions[0], positions[1], positions[2]}, {positions[0], positions[1], positions[2]}};
  for (std::size_t i = 3; i < positions.size(); i += 3) {
    b.min = {std::min(b.min.x, positions[i]), std::min(b.min.y, positions[i + 1]),
             std::min(b.min.z, positions[i + 2])};
    b.max = {std::max(b.max.x, positions[i]), std::max(b.max.y, positions[i + 1]),
             std::max(b.max.z, positions[i + 2])};
  }
  return b;
}

Expected<Camera> orbit_camera(std::span<const float> positions, float yaw_deg, float aspect,
                              const FramingOptions& options) {
  auto bounds = Bounds::of(positions);
  if (!bounds) return bounds.error();
  if (!(aspect > 0) || !(options.fill > 0 && options.fill <= 1) ||
      !(options.fov_y_deg > 1 && options.fov_y_deg < 170))
    return Error(Errc::kInvalidArgument,
                 "camera framing: aspect must be > 0, fill in (0, 1], field of view in (1, 170) "
                 "degrees");
  const Vec3 up = normalized(options.axes.up);
  // The forward axis without its component along up, so that the camera stays level.
  const Vec3 forward = normalized(options.axes.forward - dot(options.axes.forward, up) * up);
  if (length(up) == 0 || length(forward) < 1e-3f)
    return Error(Errc::kInvalidArgument,
                 "camera framing: the up and forward axes must be non-zero and not parallel");

  // The viewer's right in the front view (the subject's left).
  const Vec3 right = cross(-1.0f * forward, up);
  const float yaw = yaw_deg * std::numbers::pi_v<float> / 180.0f;
  const Vec3 to_eye = normalized(std::cos(yaw) * forward + std::sin(yaw) * right);
  const Vec3 cam_right = normalized(cross(-1.0f * to_eye, up));
  const Vec3 cam_up = cross(cam_right, -1.0f * to_eye);

  const float tan_y =
      std::tan(0.5f * options.fov_y_deg * std::numbers::pi_v<float> / 180.0f) * options.fill;
  const float tan_x = tan_y * aspect;
  // Each vertex at (x, y, z) in the camera's frame about `centre` (z toward the camera) is in
  // view when |x| <= (d - z) tan_x and |y| <= (d - z) tan_y.
  const auto fit_distance = [&](Vec3 centre, float* nearest) {
    float distance = 0;
    *nearest = 0;
    for (std::size_t i = 0; i < positions.size(); i += 3) {
      const Vec3 rel = Vec3{positions[i], positions[i + 1], positions[i + 2]} - centre;
      const float x = dot(rel, cam_right), y = dot(rel, cam_up), z = dot(rel, to_eye);
      distance = std::max({distance, z + std::abs(x) / tan_x, z + std::abs(y) / tan_y});
      *nearest = std::max(*nearest, z);
    }
    return distance > 0 ? distance : 1.0f;  // a single point
  };
  // Start at the bounding-box centre, then move the camera sideways (and up or down) so that
  // the projected extent is centred in the image: a turned face is not symmetric about the
  // box's centre.
  Vec3 centre = bounds->centre();
  float nearest = 0;
  float distance = fit_distance(centre, &nearest);
  for (int pass = 0; pass < 2; ++pass) {
    float u_min = 1e30f, u_max = -1e30f, v_min = 1e30f, v_max = -1e30f;
    for (std::size_t i = 0; i < positions.size(); i += 3) {
      const Vec3 rel = Vec3{positions[i], positions[i + 1], positions[i + 2]} - centre;
      const float depth = distance - dot(rel, to_eye);
      const float u = dot(rel, cam_right) / depth, v = dot(rel, cam_up) / depth;
      u_min = std::min(u_min, u);
      u_max = std::max(u_max, u);
      v_min = std::min(v_min, v);
      v_max = std::max(v_max, v);
    }
    centre = centre + (0.5f * (u_min + u_max) * distance) * cam_right +
             (0.5f * (v_min + v_max) * distance) * cam_up;
    distance = fit_distance(centre, &nearest);
  }
  Camera camera;
  camera.eye = centre + distance * to_eye;
  camera.target = centre;
  camera.up = up;
  camera.fov_y_deg = options.fov_y_deg;
  camera.near_mm = std::max(0.01f, 0.1f * (distance - nearest));
  return camera;
}

Expected<Camera> frame_camera(std::span<const float> positions, CameraPreset preset, float aspect,
                              const FramingOptions& options) {
  const float yaw = preset == CameraPreset::kThreeQuarter ? kThreeQuarterYawDeg : 0.0f;
  return orbit_camera(positions, yaw, aspect, options);
}

}  // namespace mt::render
