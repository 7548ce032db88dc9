#include "mt/facekit/region_masks.h"

#include <algorithm>
#include <cmath>
#include <nlohmann/json.hpp>

#include "mt/mesh/detail/file_util.h"

namespace mt::facekit {

// The whole-file helpers and the OBJ reader of mt::mesh (mt/mesh/detail/).
namespace detail {
using namespace ::mt::mesh::detail;  // NOLINT
}  // namespace detail

namespace {

constexpr const char* kFormat = "meshtalk-region-masks";
constexpr int kVersion = 1;
constexpr const char* kRuleText =
    "r_j(v) = |d_j(v)| / p99_v |d_j|; group max; smoothstep(0.05, 0.20); 2 x 1-ring "
    "smoothing (w = w/2 + mean/2); mouth = jaw*,mouth*; eyelids = eyeBlink*; upper_face = "
    "(brow*,eye*) * (1 - mouth); lips = landmarks 48-67 + vertices <= 3 mm from the lip "
    "contours with r >= 0.5 under mouthClose/mouthFunnel/mouthPucker";

bool starts_with(const std::string& s, std::string_view prefix) {
  return s.size() >= prefix.size() && s.compare(0, prefix.size(), prefix) == 0;
}

float smoothstep(float lo, float hi, float x) {
  const float t = std::clamp((x - lo) / (hi - lo), 0.0f, 1.0f);
  return t * t * (3.0f - 2.0f * t);
}

// r_j(v) for every shape j, V values per shape.
std::vector<std::vector<float>> relative_motion(const FaceModel& model) {
  const uint32_t v = model.vertex_count();
  std::vector<std::vector<float>> r(model.expression_count());
  std::vector<float> sorted(v);
  for (uint32_t j = 0; j < model.expression_count(); ++j) {
    const auto d = model.expression_basis(j);
    auto& rj = r[j];
    rj.resize(v);
    for (uint32_t i = 0; i < v; ++i)
      rj[i] = std::sqrt(d[3 * i] * d[3 * i] + d[3 * i + 1] * d[3 * i + 1] +
                        d[3 * i + 2] * d[3 * i + 2]);
    sorted = rj;
    const auto k = static_cast<std::ptrdiff_t>(std::floor(0.99 * (v - 1)));
    std::nth_element(sorted.begin(), sorted.begin() + k, sorted.end());
    const float scale = sorted[static_cast<std::size_t>(k)];
    for (float& x : rj) x = scale > 0.0f ? x / scale : 0.0f;
  }
  return r;
}

// 1-ring neighbours as compressed rows: neighbours of i are adj[start[i], start[i+1]).
struct Adjacency {
  std::vector<uint32_t> start, adj;
};

Adjacency adjacency(const FaceModel& model) {
  const uint32_t v = model.vertex_count();
  std::vector<std::vector<uint32_t>> lists(v);
  const auto tri = model.triangles();
  for (std::size_t t = 0; t < tri.size(); t += 3) {
    for (int e = 0; e < 3; ++e) {
      const uint32_t a = tri[t + e], b = tri[t + (e + 1) % 3];
      lists[a].push_back(b);
      lists[b].push_back(a);
    }
  }
  Adjacency out;
  out.start.reserve(v + 1);
  out.start.push_back(0);
  for (auto& l : lists) {
    std::sort(l.begin(), l.end());
    l.erase(std::unique(l.begin(), l.end()), l.end());
    out.adj.insert(out.adj.end(), l.begin(), l.end());
    out.start.push_back(static_cast<uint32_t>(out.adj.size()));
  }
  return out;
}

std::vector<float> group_mask(const std::vector<std::vector<float>>& r,
                              const std::vector<uint32_t>& group, const Adjacency& adj,
                              uint32_t v) {
  std::vector<float> w(v, 0.0f);
  for (uint32_t i = 0; i < v; ++i) {
    float m = 0.0f;
    for (uint32_t j : group) m = std::max(m, r[j][i]);
    w[i] = smoothstep(kMaskLow, kMaskHigh, m);
  }
  std::vector<float> next(v);
  for (int it = 0; it < kMaskSmoothIterations; ++it) {
    for (uint32_t i = 0; i < v; ++i) {
      const uint32_t b = adj.start[i], e = adj.start[i + 1];
      if (b == e) {
        next[i] = w[i];
        continue;
      }
      float sum = 0.0f;
      for (uint32_t k = b; k < e; ++k) sum += w[adj.adj[k]];
      next[i] = std::clamp(0.5f * w[i] + 0.5f * sum / static_cast<float>(e - b), 0.0f, 1.0f);
    }
    w.swap(next);
  }
  return w;
}

float point_segment_distance(const float* p, const float* a, const float* b) {
  float ab[3], ap[3];
  for (int k = 0; k < 3; ++k) {
    ab[k] = b[k] - a[k];
    ap[k] = p[k] - a[k];
  }
  const float len2 = ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2];
  float t = len2 > 0.0f ? (ap[0] * ab[0] + ap[1] * ab[1] + ap[2] * ab[2]) / len2 : 0.0f;
  t = std::clamp(t, 0.0f, 1.0f);
  float d2 = 0.0f;
  for (int k = 0; k < 3; ++k) {
    const float q = ap[k] - t * ab[k];
    d2 += q * q;
  }
  return std::sqrt(d2);
}

}  // namespace

Expected<RegionMasks> compute_region_masks(const FaceModel& model) {
  const uint32_t v = model.vertex_count();
  const auto& names = model.expression_names();
  std::vector<uint32_t> mouth, eyelids, upper, lips;
  for (uint32_t j = 0; j < names.size(); ++j) {
    const std::string& n = names[j];
    if (starts_with(n, "jaw") || starts_with(n, "mouth")) mouth.push_back(j);
    if (starts_with(n, "eyeBlink")) eyelids.push_back(j);
    if (starts_with(n, "brow") || starts_with(n, "eye")) upper.push_back(j);
    if (n == "mouthClose" || n == "mouthFunnel" || n == "mouthPucker") lips.push_back(j);
  }
  const auto missing = [&](const char* what) {
    return Error(Errc::kNotSupported,
                 "region masks: the model in " + model.dir() + " has no " + what + " shape");
  };
  if (mouth.empty()) return missing("jaw*/mouth*");
  if (eyelids.empty()) return missing("eyeBlink*");
  if (upper.empty()) return missing("brow*/eye*");
  if (lips.empty()) return missing("mouthClose/mouthFunnel/mouthPucker");

  const auto r = relative_motion(model);
  const Adjacency adj = adjacency(model);
  RegionMasks masks;
  masks.mouth = group_mask(r, mouth, adj, v);
  masks.eyelids = group_mask(r, eyelids, adj, v);
  masks.upper_face = group_mask(r, upper, adj, v);
  for (uint32_t i = 0; i < v; ++i) masks.upper_face[i] *= 1.0f - masks.mouth[i];

  // Lip vertices: the contour landmarks, and the strongly moved vertices near the contours.
  const auto& lm = model.landmarks();
  const auto neutral = model.neutral();
  std::vector<std::pair<uint32_t, uint32_t>> segments;
  for (std::size_t i = kFirstLipLandmark; i < kFirstInnerLipLandmark; ++i) {
    const std::size_t next = i + 1 == kFirstInnerLipLandmark ? kFirstLipLandmark : i + 1;
    segments.emplace_back(lm[i], lm[next]);
  }
  for (std::size_t i = kFirstInnerLipLandmark; i < kLandmarkCount; ++i) {
    const std::size_t next = i + 1 == kLandmarkCount ? kFirstInnerLipLandmark : i + 1;
    segments.emplace_back(lm[i], lm[next]);
  }
  for (std::size_t i = kFirstLipLandmark; i < kLandmarkCount; ++i)
    masks.lip_vertices.push_back(lm[i]);
  for (uint32_t i = 0; i < v; ++i) {
    float motion = 0.0f;
    for (uint32_t j : lips) motion = std::max(motion, r[j][i]);
    if (motion < kLipMotion) continue;
    float dist = INFINITY;
    for (const auto& [a, b] : segments) {
      dist =
          std::min(dist, point_segment_distance(&neutral[3 * i], &neutral[3 * a], &neutral[3 * b]));
    }
    if (dist <= kLipContourMm) masks.lip_vertices.push_back(i);
  }
  std::sort(masks.lip_vertices.begin(), masks.lip_vertices.end());
  masks.lip_vertices.erase(std::unique(masks.lip_vertices.begin(), masks.lip_vertices.end()),
                           masks.lip_vertices.end());
  return masks;
}

std::string masks_to_json(const RegionMasks& masks) {
  using ojson = nlohmann::ordered_json;
  ojson j;
  j["format"] = kFormat;
  j["version"] = kVersion;
  j["vertex_count"] = masks.vertex_count();
  j["rule"] = kRuleText;
  // float → double is exact, and nlohmann writes the shortest text that reads back as the
  // same double, hence the same float.
  j["mouth"] = masks.mouth;
  j["eyelids"] = masks.eyelids;
  j["upper_face"] = masks.upper_face;
  j["lip_vertices"] = masks.lip_vertices;
  return j.dump() + "\n";
}

Expected<RegionMasks> masks_from_json(std::string_view text, const std::string& origin) {
  using nlohmann::json;
  const json root = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded() || !root.is_object())
    return Error(Errc::kCorrupt, origin + ": not a JSON object");
  const auto bad = [&](const std::string& key, const std::string& want) {
    return Error(Errc::kCorrupt, origin + ": '" + key + "' " + want);
  };
  const auto format = root.find("format");
  if (format == root.end() || !format->is_string() || format->get<std::string>() != kFormat)
    return bad("format", std::string("must be \"") + kFormat + "\"");
  const auto version = root.find("version");
  if (version == root.end() || !version->is_number_integer()) return bad("version", "is missing");
  if (version->get<int64_t>() != kVersion) {
    return Error(Errc::kNotSupported, origin + ": version " + version->dump() +
                                          " not supported (this build reads " +
                                          std::to_string(kVersion) + ")");
  }
  const auto count = root.find("vertex_count");
  if (count == root.end() || !count->is_number_unsigned() || count->get<uint64_t>() == 0 ||
      count->get<uint64_t>() > 100'000'000)
    return bad("vertex_count", "must be a positive whole number");
  const std::size_t v = count->get<uint64_t>();

  RegionMasks masks;
  for (auto [key, out] : {std::pair{"mouth", &masks.mouth}, std::pair{"eyelids", &masks.eyelids},
                          std::pair{"upper_face", &masks.upper_face}}) {
    const auto a = root.find(key);
    if (a == root.end() || !a->is_array() || a->size() != v)
      return bad(key, "must be an array of vertex_count = " + std::to_string(v) + " numbers");
    out->reserve(v);
    for (std::size_t i = 0; i < v; ++i) {
      const json& e = (*a)[i];
      if (!e.is_number() || !(e.get<double>() >= 0.0 && e.get<double>() <= 1.0))
        return bad(std::string(key) + "[" + std::to_string(i) + "]",
                   "is " + e.dump() + ", expected a number in [0, 1]");
      out->push_back(static_cast<float>(e.get<double>()));
    }
  }
  const auto lips = root.find("lip_vertices");
  if (lips == root.end() || !lips->is_array() || lips->empty())
    return bad("lip_vertices", "must be a non-empty array of vertex indices");
  for (std::size_t i = 0; i < lips->size(); ++i) {
    const json& e = (*lips)[i];
    if (!e.is_number_unsigned() || e.get<uint64_t>() >= v)
      return bad("lip_vertices[" + std::to_string(i) + "]",
                 "is " + e.dump() + ", expected a vertex index < " + std::to_string(v));
    masks.lip_vertices.push_back(static_cast<uint32_t>(e.get<uint64_t>()));
  }
  return masks;
}

Status write_masks_json(const std::string& path, const RegionMasks& masks) {
  return detail::write_file(path, masks_to_json(masks));
}

Expected<RegionMasks> read_masks_json(const std::string& path) {
  auto text = detail::read_text_file(path);
  if (!text) return text.error();
  return masks_from_json(*text, path);
}

}  // namespace mt::facekit
