// A software rasteriser for face meshes: z-buffer, smooth (per-pixel Blinn-Phong) shading
// with per-vertex normals recomputed every frame, optional per-vertex colours (error
// heat-maps, region masks), supersampled anti-aliasing. Single-threaded and deterministic.
//
//   mt::render::Renderer renderer;                       // 640×640, 2×2 supersampling
//   auto camera = mt::render::frame_camera(positions, CameraPreset::kFront, 1.0f);
//   mt::render::Image image;
//   Status st = renderer.render({positions, triangles}, *camera, &image);
#pragma once

#include <cstdint>
#include <span>
#include <vector>

#include "mt/core/error.h"
#include "mt/render/camera.h"
#include "mt/render/image.h"

namespace mt::render {

// A triangle mesh the caller owns for the duration of a call: V×3 float positions and T×3
// vertex indices (either winding; both sides are drawn and lit).
struct MeshView {
  std::span<const float> positions;
  std::span<const uint32_t> triangles;
};

struct Light {
  Vec3 direction;  // camera space, from the surface toward the light (normalised on use)
  Vec3 colour;     // linear RGB intensity
};

// Colours are linear RGB (the image is sRGB-encoded at the end).
struct ShadingOptions {
  Vec3 albedo{0.62f, 0.37f, 0.27f};                           // skin
  Light key{{-0.62f, 0.55f, 0.56f}, {1.05f, 0.98f, 0.90f}};   // upper left, warm
  Light fill{{0.70f, -0.05f, 0.50f}, {0.17f, 0.20f, 0.25f}};  // right, cool, dim
  Vec3 ambient{0.05f, 0.05f, 0.06f};
  float specular = 0.10f;   // Blinn-Phong strength (white), subtle
  float shininess = 28.0f;  // Blinn-Phong exponent
  Vec3 background_top{0.055f, 0.060f, 0.072f};
  Vec3 background_bottom{0.014f, 0.015f, 0.018f};
};

struct RenderOptions {
  int width = 640;  // output size in pixels, 1..8192
  int height = 640;
  int supersample = 2;  // n×n samples per pixel (1..4), box-filtered
  ShadingOptions shading;
};

class Renderer {
 public:
  explicit Renderer(RenderOptions options = {}) : options_(options) {}

  // Draws `mesh` seen by `camera` into *out (resized to options().width × height).
  // `vertex_colours`, when not empty, holds V×3 linear RGB values in [0, 1] that replace
  // the albedo (see heatmap_colours). Checked at the front door: kInvalidArgument for bad
  // options, positions that are not V×3, a triangle index ≥ V, vertex_colours of the wrong
  // size or a degenerate camera; nothing is drawn then. Triangles crossing the camera's
  // near plane are skipped (no clipping). Not thread-safe: one Renderer per thread (it
  // keeps its buffers between calls, so a sequence of frames allocates once).
  Status render(const MeshView& mesh, const Camera& camera, Image* out,
                std::span<const float> vertex_colours = {});

  const RenderOptions& options() const { return options_; }
  RenderOptions& options() { return options_; }

 private:
  RenderOptions options_;
  struct Sample {
    float inv_depth;   // 1 / view depth; 0: empty
    int32_t triangle;  // -1: background
  };
  std::vector<Sample> samples_;  // at the supersampled resolution, row-major
  // Per-vertex and per-triangle data, rebuilt per frame.
  std::vector<float> normals_, screen_;  // view-space normals; x, y, 1/depth
  std::vector<uint8_t> back_facing_;
};

// Area-weighted vertex normals (the sum of the adjacent triangles' cross products,
// normalised; a vertex without triangles gets 0 0 0). Resizes *normals to V×3.
// Precondition: the mesh was validated (indices < V).
void compute_vertex_normals(const MeshView& mesh, std::vector<float>* normals);

// Per-vertex colours for a per-vertex scalar: `lo` maps to dark blue, `hi` to dark red,
// through cyan, green, yellow and orange (values outside are clamped; NaN is grey).
// Linear RGB, V×3, for Renderer::render's vertex_colours.
std::vector<float> heatmap_colours(std::span<const float> values, float lo, float hi);

}  // namespace mt::render
