// The rasteriser. Two passes over a supersampled buffer:
//  1. visibility: every triangle is scan-converted with integer edge functions (8 bits of
//     sub-pixel precision, the top-left rule, so shared edges are drawn exactly once) and a
//     z-buffer of 1/depth keeps the nearest triangle per sample (8 bytes a sample, so that
//     the buffer stays small in cache);
//  2. shading, deferred and multisample-style: per pixel, the samples that one triangle
//     covers are lit once at their mean position, with perspective-correct interpolation
//     of the view-space normal and position and Blinn-Phong per light (Blinn, "Models of
//     light reflection for computer synthesized pictures", SIGGRAPH 1977); the pixel is the
//     sample-weighted mean in linear light, then sRGB-encoded (IEC 61966-2-1).
#include "mt/render/renderer.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numbers>
#include <string>

namespace mt::render {
namespace {

constexpr int kSubPixelBits = 8;
constexpr int64_t kSubPixel = int64_t{1} << kSubPixelBits;
constexpr int kMaxSize = 8192;

float srgb_encode(float linear) {
  linear = std::clamp(linear, 0.0f, 1.0f);
  return linear <= 0.0031308f ? 12.92f * linear : 1.055f * std::pow(linear, 1.0f / 2.4f) - 0.055f;
}

float srgb_decode(float encoded) {
  return encoded <= 0.04045f ? encoded / 12.92f : std::pow((encoded + 0.055f) / 1.055f, 2.4f);
}

constexpr int kSrgbTableSize = 4096;

// Linear [0, 1] in kSrgbTableSize steps → 8-bit sRGB.
const std::array<uint8_t, kSrgbTableSize + 1>& srgb_table() {
  static const auto table = [] {
    std::array<uint8_t, kSrgbTableSize + 1> t{};
    for (int i = 0; i <= kSrgbTableSize; ++i) {
      const float v = srgb_encode(static_cast<float>(i) / kSrgbTableSize);
      t[i] = static_cast<uint8_t>(std::lround(v * 255.0f));
    }
    return t;
  }();
  return table;
}

Status invalid(const std::string& what) { return Error(Errc::kInvalidArgument, "render: " + what); }

Vec3 load3(const float* p) { return {p[0], p[1], p[2]}; }

// Pixels → fixed point, rounded half away from zero (|v| <= 1e6, see the clamp below).
int64_t to_fixed(float v) {
  const double f = static_cast<double>(v) * static_cast<double>(kSubPixel);
  return static_cast<int64_t>(f + (f >= 0 ? 0.5 : -0.5));
}

}  // namespace

void compute_vertex_normals(const MeshView& mesh, std::vector<float>* normals) {
  const std::span<const float> p = mesh.positions;
  normals->assign(p.size(), 0.0f);
  float* n = normals->data();
  const std::span<const uint32_t> t = mesh.triangles;
  for (std::size_t i = 0; i + 2 < t.size(); i += 3) {
    const uint32_t a = t[i], b = t[i + 1], c = t[i + 2];
    const Vec3 pa = load3(&p[3 * a]);
    // |cross| is twice the triangle's area: larger triangles weigh more.
    const Vec3 w = cross(load3(&p[3 * b]) - pa, load3(&p[3 * c]) - pa);
    for (const uint32_t v : {a, b, c}) {
      n[3 * v] += w.x;
      n[3 * v + 1] += w.y;
      n[3 * v + 2] += w.z;
    }
  }
  for (std::size_t v = 0; v < p.size(); v += 3) {
    const Vec3 u = normalized(load3(&n[v]));
    n[v] = u.x;
    n[v + 1] = u.y;
    n[v + 2] = u.z;
  }
}

std::vector<float> heatmap_colours(std::span<const float> values, float lo, float hi) {
  // Control points in sRGB, evenly spaced: dark blue, azure, teal, yellow-green, orange, dark red.
  static const std::array<Vec3, 6> kStops = {{{0.10f, 0.14f, 0.55f},
                                              {0.12f, 0.52f, 0.92f},
                                              {0.18f, 0.80f, 0.62f},
                                              {0.78f, 0.88f, 0.22f},
                                              {0.98f, 0.58f, 0.10f},
                                              {0.68f, 0.07f, 0.05f}}};
  std::vector<float> out(values.size() * 3);
  const float span = hi - lo;
  for (std::size_t i = 0; i < values.size(); ++i) {
    Vec3 c{0.5f, 0.5f, 0.5f};
    if (!std::isnan(values[i])) {
      float t = span != 0 ? (values[i] - lo) / span : 0.0f;
      t = std::clamp(t, 0.0f, 1.0f) * static_cast<float>(kStops.size() - 1);
      const std::size_t k = std::min(static_cast<std::size_t>(t), kStops.size() - 2);
      const float f = t - static_cast<float>(k);
      c = (1.0f - f) * kStops[k] + f * kStops[k + 1];
    }
    out[3 * i] = srgb_decode(c.x);
    out[3 * i + 1] = srgb_decode(c.y);
    out[3 * i + 2] = srgb_decode(c.z);
  }
  return out;
}

Image side_by_side(const Image& left, const Image& right) {
  if (left.height != right.height || left.empty() || right.empty()) return {};
  Image out(left.width + right.width, left.height);
  const std::size_t lrow = static_cast<std::size_t>(left.width) * 3;
  const std::size_t rrow = static_cast<std::size_t>(right.width) * 3;
  for (int y = 0; y < out.height; ++y) {
    std::copy_n(left.pixel(0, y), lrow, out.pixel(0, y));
    std::copy_n(right.pixel(0, y), rrow, out.pixel(left.width, y));
  }
  return out;
}

Status Renderer::render(const MeshView& mesh, const Camera& camera, Image* out,
                        std::span<const float> vertex_colours) {
  // --- Front door: everything below trusts these.
  const RenderOptions& o = options_;
  if (out == nullptr) return invalid("no output image");
  if (o.width < 1 || o.width > kMaxSize || o.height < 1 || o.height > kMaxSize)
    return invalid("image size " + std::to_string(o.width) + "x" + std::to_string(o.height) +
                   " out of range 1.." + std::to_string(kMaxSize));
  if (o.supersample < 1 || o.supersample > 4)
    return invalid("supersample " + std::to_string(o.supersample) + " out of range 1..4");
  if (mesh.positions.size() % 3 != 0)
    return invalid(std::to_string(mesh.positions.size()) + " position floats: not V x 3");
  if (mesh.triangles.size() % 3 != 0)
    return invalid(std::to_string(mesh.triangles.size()) + " triangle indices: not T x 3");
  const std::size_t vertex_count = mesh.positions.size() / 3;
  for (std::size_t i = 0; i < mesh.triangles.size(); ++i) {
    if (mesh.triangles[i] >= vertex_count)
      return invalid("triangle " + std::to_string(i / 3) + " uses vertex " +
                     std::to_string(mesh.triangles[i]) + " of " + std::to_string(vertex_count));
  }
  if (!vertex_colours.empty() && vertex_colours.size() != mesh.positions.size())
    return invalid(std::to_string(vertex_colours.size()) + " colour floats for " +
                   std::to_string(vertex_count) + " vertices (need V x 3)");
  const Vec3 forward = normalized(camera.target - camera.eye);
  const Vec3 right = normalized(cross(forward, camera.up));
  if (length(forward) == 0 || length(right) == 0 || !(camera.fov_y_deg > 1) ||
      !(camera.fov_y_deg < 170) || !(camera.near_mm > 0))
    return invalid("degenerate camera (eye at target, up along the view, or bad fov / near)");
  const Vec3 up = cross(right, forward);

  // --- Per-vertex set-up: normals, view space, screen space.
  const int ss = o.supersample;
  const int sw = o.width * ss, sh = o.height * ss;
  const std::size_t samples = static_cast<std::size_t>(sw) * sh;
  samples_.assign(samples, Sample{0.0f, -1});

  compute_vertex_normals(mesh, &normals_);
  screen_.resize(mesh.positions.size());
  const float focal = 1.0f / std::tan(0.5f * camera.fov_y_deg * std::numbers::pi_v<float> / 180.0f);
  const float aspect = static_cast<float>(o.width) / static_cast<float>(o.height);
  const float half_w = 0.5f * static_cast<float>(sw), half_h = 0.5f * static_cast<float>(sh);
  for (std::size_t v = 0; v < vertex_count; ++v) {
    const Vec3 rel = load3(&mesh.positions[3 * v]) - camera.eye;
    const Vec3 p{dot(rel, right), dot(rel, up), -dot(rel, forward)};  // camera looks down -z
    const Vec3 n = load3(&normals_[3 * v]);
    normals_[3 * v] = dot(n, right);
    normals_[3 * v + 1] = dot(n, up);
    normals_[3 * v + 2] = -dot(n, forward);
    const float depth = -p.z;
    if (depth < camera.near_mm) {
      screen_[3 * v + 2] = -1.0f;  // marks the vertex as not drawable
      continue;
    }
    const float inv = 1.0f / depth;
    // Far off-screen vertices are clamped so that fixed-point products stay within int64.
    screen_[3 * v] = std::clamp(half_w * (1.0f + focal / aspect * p.x * inv), -1e6f, 1e6f);
    screen_[3 * v + 1] = std::clamp(half_h * (1.0f - focal * p.y * inv), -1e6f, 1e6f);
    screen_[3 * v + 2] = inv;
  }

  // --- Pass 1: visibility.
  const std::size_t triangle_count = mesh.triangles.size() / 3;
  back_facing_.assign(triangle_count, 0);
  for (std::size_t t = 0; t < triangle_count; ++t) {
    uint32_t idx[3] = {mesh.triangles[3 * t], mesh.triangles[3 * t + 1], mesh.triangles[3 * t + 2]};
    if (screen_[3 * idx[0] + 2] <= 0 || screen_[3 * idx[1] + 2] <= 0 ||
        screen_[3 * idx[2] + 2] <= 0)
      continue;
    int64_t x[3], y[3];
    for (int k = 0; k < 3; ++k) {
      x[k] = to_fixed(screen_[3 * idx[k]]);
      y[k] = to_fixed(screen_[3 * idx[k] + 1]);
    }
    int64_t area = (x[1] - x[0]) * (y[2] - y[0]) - (y[1] - y[0]) * (x[2] - x[0]);
    if (area == 0) continue;
    // With the image's y axis pointing down, a triangle that winds counter-clockwise in
    // camera space (facing the camera) has a negative area here.
    back_facing_[t] = area > 0 ? 1 : 0;
    if (area < 0) {  // make the area positive: interior where all edge functions are >= 0
      std::swap(x[1], x[2]);
      std::swap(y[1], y[2]);
      std::swap(idx[1], idx[2]);
      area = -area;
    }
    const int64_t min_x = std::min({x[0], x[1], x[2]}), max_x = std::max({x[0], x[1], x[2]});
    const int64_t min_y = std::min({y[0], y[1], y[2]}), max_y = std::max({y[0], y[1], y[2]});
    // Pixel centres sit at (p + 1/2) pixels.
    const int64_t half = kSubPixel / 2;
    const int64_t px0 = std::max<int64_t>(0, (min_x - half + kSubPixel - 1) >> kSubPixelBits);
    const int64_t px1 = std::min<int64_t>(sw - 1, (max_x - half) >> kSubPixelBits);
    const int64_t py0 = std::max<int64_t>(0, (min_y - half + kSubPixel - 1) >> kSubPixelBits);
    const int64_t py1 = std::min<int64_t>(sh - 1, (max_y - half) >> kSubPixelBits);
    if (px0 > px1 || py0 > py1) continue;

    // Edge k is opposite vertex k: e_k(p) = (b - a) x (p - a) for the edge a → b.
    int64_t row[3], step_x[3], step_y[3];
    double inv_step_x[3];
    const int64_t cx = px0 * kSubPixel + half, cy = py0 * kSubPixel + half;
    for (int k = 0; k < 3; ++k) {
      const int a = (k + 1) % 3, b = (k + 2) % 3;
      const int64_t dx = x[b] - x[a], dy = y[b] - y[a];
      // Top-left rule: a sample exactly on an edge belongs to the triangle only if the edge
      // is a left edge or a top edge.
      const bool top_left = dy < 0 || (dy == 0 && dx > 0);
      row[k] = dx * (cy - y[a]) - dy * (cx - x[a]) - (top_left ? 0 : 1);
      step_x[k] = -dy * kSubPixel;
      inv_step_x[k] = step_x[k] != 0 ? 1.0 / static_cast<double>(step_x[k]) : 0.0;
      step_y[k] = dx * kSubPixel;
    }
    const float inv_area = 1.0f / static_cast<float>(area);
    const float iw0 = screen_[3 * idx[0] + 2], iw1 = screen_[3 * idx[1] + 2],
                iw2 = screen_[3 * idx[2] + 2];
    const int32_t tri = static_cast<int32_t>(t);
    for (int64_t py = py0; py <= py1; ++py) {
      // The row's covered span, solved from the three edge functions (each is linear in x),
      // so that the loop below tests nothing but depth.
      int64_t lo = 0, hi = px1 - px0;
      for (int k = 0; k < 3 && lo <= hi; ++k) {
        const int64_t e = row[k], d = step_x[k];
        if (d == 0) {
          if (e < 0) hi = -1;
        } else if (d > 0) {  // first n with e + n d >= 0; the floating-point guess is fixed up
          if (e < 0) {
            auto n = static_cast<int64_t>(static_cast<double>(-e) * inv_step_x[k]);
            while (e + n * d < 0) ++n;
            while (n > 0 && e + (n - 1) * d >= 0) --n;
            lo = std::max(lo, n);
          }
        } else if (e < 0) {
          hi = -1;
        } else {  // last n with e + n d >= 0
          auto n = static_cast<int64_t>(static_cast<double>(e) * -inv_step_x[k]);
          while (e + n * d < 0) --n;
          while (e + (n + 1) * d >= 0) ++n;
          hi = std::min(hi, n);
        }
      }
      if (lo <= hi) {
        int64_t e1 = row[1] + lo * step_x[1], e2 = row[2] + lo * step_x[2];
        std::size_t s = static_cast<std::size_t>(py) * sw + static_cast<std::size_t>(px0 + lo);
        for (int64_t n = lo; n <= hi; ++n, ++s) {
          const float l1 = static_cast<float>(e1) * inv_area;
          const float l2 = static_cast<float>(e2) * inv_area;
          const float iw = iw0 + l1 * (iw1 - iw0) + l2 * (iw2 - iw0);
          Sample& sample = samples_[s];
          if (iw > sample.inv_depth) sample = {iw, tri};
          e1 += step_x[1];
          e2 += step_x[2];
        }
      }
      row[0] += step_y[0];
      row[1] += step_y[1];
      row[2] += step_y[2];
    }
  }

  // --- Pass 2: shading and the box filter.
  const ShadingOptions& sh_o = o.shading;
  struct LightDirs {
    Vec3 l, h, colour;
  };
  // Blinn's half vector for a distant viewer on the camera's axis (0 0 1): constant per light,
  // so the specular term costs a dot product. (Within the few degrees that a framed face
  // spans, the highlight moves imperceptibly.)
  LightDirs lights[2];
  const Light* given[2] = {&sh_o.key, &sh_o.fill};
  for (int i = 0; i < 2; ++i) {
    const Vec3 l = normalized(given[i]->direction);
    lights[i] = {l, normalized(l + Vec3{0, 0, 1}), given[i]->colour};
  }
  // (n.h)^shininess from a table: one pow per table entry instead of per sample and light.
  constexpr int kSpecTable = 1024;
  std::array<float, kSpecTable + 1> spec_table;
  for (int i = 0; i <= kSpecTable; ++i)
    spec_table[i] = sh_o.specular *
                    std::pow(static_cast<float>(i) / kSpecTable, std::max(sh_o.shininess, 1.0f));
  const bool coloured = !vertex_colours.empty();
  const std::array<uint8_t, kSrgbTableSize + 1>& srgb = srgb_table();
  const float* vn = normals_.data();
  const float inv_samples = 1.0f / static_cast<float>(ss * ss);

  out->width = o.width;
  out->height = o.height;
  out->rgb.resize(static_cast<std::size_t>(o.width) * o.height * 3);
  // The colour of triangle `tri` at sample position (px, py) (supersampled pixels; inside it).
  const auto shade = [&](int32_t tri, float px, float py) -> Vec3 {
    const uint32_t* ti = &mesh.triangles[3 * static_cast<std::size_t>(tri)];
    const float* a = &screen_[3 * ti[0]];
    const float* b = &screen_[3 * ti[1]];
    const float* c = &screen_[3 * ti[2]];
    // Screen-space barycentrics of vertices 1 and 2 from 2-D cross products.
    const float abx = b[0] - a[0], aby = b[1] - a[1], acx = c[0] - a[0], acy = c[1] - a[1];
    const float apx = px - a[0], apy = py - a[1];
    const float det = abx * acy - aby * acx;
    const float inv_det = det != 0 ? 1.0f / det : 0.0f;
    const float b1 = (apx * acy - apy * acx) * inv_det;
    const float b2 = (abx * apy - aby * apx) * inv_det;
    // Perspective-correct weights: screen-space weights divided by depth, renormalised.
    float q0 = (1.0f - b1 - b2) * a[2];
    float q1 = b1 * b[2];
    float q2 = b2 * c[2];
    const float qn = 1.0f / (q0 + q1 + q2);
    q0 *= qn;
    q1 *= qn;
    q2 *= qn;
    Vec3 n = q0 * load3(vn + 3 * ti[0]) + q1 * load3(vn + 3 * ti[1]) + q2 * load3(vn + 3 * ti[2]);
    if (back_facing_[tri]) n = -1.0f * n;  // the far side of an open surface
    n = normalized(n);
    Vec3 albedo = sh_o.albedo;
    if (coloured) {
      albedo = q0 * load3(&vertex_colours[3 * ti[0]]) + q1 * load3(&vertex_colours[3 * ti[1]]) +
               q2 * load3(&vertex_colours[3 * ti[2]]);
    }
    Vec3 diffuse = sh_o.ambient, specular{};
    for (const LightDirs& light : lights) {
      const float nl = dot(n, light.l);
      if (nl <= 0) continue;
      diffuse = diffuse + nl * light.colour;
      const float nh = std::clamp(dot(n, light.h), 0.0f, 1.0f);
      specular = specular + spec_table[static_cast<int>(nh * kSpecTable)] * light.colour;
    }
    return Vec3{albedo.x * diffuse.x, albedo.y * diffuse.y, albedo.z * diffuse.z} + specular;
  };

  // As multisampling does: the samples of a pixel that one triangle covers are shaded once,
  // at their mean barycentrics, and weighted by their number. Inside a triangle that is one
  // shading per pixel; along edges, one per triangle present.
  const auto encode = [&srgb](float linear) {
    return srgb[static_cast<int>(std::clamp(linear, 0.0f, 1.0f) * kSrgbTableSize + 0.5f)];
  };
  float reciprocal[17] = {0};
  for (int k = 1; k <= 16; ++k) reciprocal[k] = 1.0f / static_cast<float>(k);
  int32_t group_tri[16];
  float group_x[16], group_y[16];
  int group_n[16];
  for (int y = 0; y < o.height; ++y) {
    const float fy = (static_cast<float>(y) + 0.5f) / static_cast<float>(o.height);
    const Vec3 bg = (1.0f - fy) * sh_o.background_top + fy * sh_o.background_bottom;
    const uint8_t bg8[3] = {encode(bg.x), encode(bg.y), encode(bg.z)};
    uint8_t* dst = out->pixel(0, y);
    for (int x = 0; x < o.width; ++x, dst += 3) {
      const std::size_t first =
          static_cast<std::size_t>(y * ss) * sw + static_cast<std::size_t>(x) * ss;
      const int32_t tri0 = samples_[first].triangle;
      // Most pixels lie inside one triangle or wholly in the background.
      bool uniform = true;
      for (int sy = 0; sy < ss && uniform; ++sy) {
        const Sample* row = &samples_[first + static_cast<std::size_t>(sy) * sw];
        for (int sx = 0; sx < ss; ++sx) uniform = uniform && row[sx].triangle == tri0;
      }
      if (uniform && tri0 < 0) {
        dst[0] = bg8[0];
        dst[1] = bg8[1];
        dst[2] = bg8[2];
        continue;
      }
      const float cx = (static_cast<float>(x) + 0.5f) * static_cast<float>(ss);
      const float cy = (static_cast<float>(y) + 0.5f) * static_cast<float>(ss);
      Vec3 colour;
      if (uniform) {
        colour = shade(tri0, cx, cy);
      } else {
        int groups = 0;
        for (int sy = 0; sy < ss; ++sy) {
          const Sample* row = &samples_[first + static_cast<std::size_t>(sy) * sw];
          for (int sx = 0; sx < ss; ++sx) {
            const int32_t tri = row[sx].triangle;
            int g = 0;
            while (g < groups && group_tri[g] != tri) ++g;
            if (g == groups) {
              group_tri[g] = tri;
              group_x[g] = group_y[g] = 0;
              group_n[g] = 0;
              ++groups;
            }
            group_x[g] += static_cast<float>(sx);
            group_y[g] += static_cast<float>(sy);
            ++group_n[g];
          }
        }
        // Sample (sx, sy) of the pixel sits at its corner + (sx + 1/2, sy + 1/2).
        const float x0 = static_cast<float>(x * ss) + 0.5f, y0 = static_cast<float>(y * ss) + 0.5f;
        Vec3 acc{};
        for (int g = 0; g < groups; ++g) {
          const float count = static_cast<float>(group_n[g]);
          if (group_tri[g] < 0) {
            acc = acc + count * bg;
          } else {
            const float inv = reciprocal[group_n[g]];
            acc = acc + count * shade(group_tri[g], x0 + group_x[g] * inv, y0 + group_y[g] * inv);
          }
        }
        colour = inv_samples * acc;
      }
      dst[0] = encode(colour.x);
      dst[1] = encode(colour.y);
      dst[2] = encode(colour.z);
    }
  }
  return Status::Ok();
}

}  // namespace mt::render
