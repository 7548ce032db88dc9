#include "manifest.h"

#include <nlohmann/json.hpp>

#include "mt/mesh/detail/file_util.h"

namespace mt::facekit::detail {

using namespace ::mt::mesh::detail;  // NOLINT: the file helpers of mt::mesh (mt/mesh/detail/)
namespace {

using nlohmann::json;

// Looks up a dotted key ("identities.shape"); nullptr when a step is missing.
const json* find(const json& root, const std::string& dotted) {
  const json* node = &root;
  std::size_t start = 0;
  while (start <= dotted.size()) {
    std::size_t end = dotted.find('.', start);
    if (end == std::string::npos) end = dotted.size();
    const std::string part = dotted.substr(start, end - start);
    if (!node->is_object()) return nullptr;
    auto it = node->find(part);
    if (it == node->end()) return nullptr;
    node = &*it;
    start = end + 1;
  }
  return node;
}

class Reader {
 public:
  Reader(const json& root, const std::string& path) : root_(root), path_(path) {}

  Expected<uint32_t> count(const std::string& key, uint64_t max = 100'000'000) const {
    const json* j = find(root_, key);
    if (j == nullptr) return missing(key);
    if (!j->is_number_unsigned() || j->get<uint64_t>() > max)
      return bad(key, *j, "a whole number ≤ " + std::to_string(max));
    return static_cast<uint32_t>(j->get<uint64_t>());
  }

  Expected<std::string> string(const std::string& key) const {
    const json* j = find(root_, key);
    if (j == nullptr) return missing(key);
    if (!j->is_string()) return bad(key, *j, "a string");
    return j->get<std::string>();
  }

  // A file name: the first word of a string such as "neutral.obj (polygons are ...)".
  Expected<std::string> file(const std::string& key) const {
    auto text = string(key);
    if (!text) return text.error();
    const std::string name = text->substr(0, text->find(' '));
    if (name.empty() || name.find('/') != std::string::npos || name == "." || name == "..")
      return bad(key, json(*text), "a file name inside the folder");
    return name;
  }

  // shape [count, vertices, 3].
  Expected<uint32_t> shape(const std::string& key, uint32_t vertices) const {
    const json* j = find(root_, key);
    if (j == nullptr) return missing(key);
    if (!j->is_array() || j->size() != 3) return bad(key, *j, "[count, vertices, 3]");
    for (const auto& e : *j)
      if (!e.is_number_unsigned()) return bad(key, *j, "[count, vertices, 3]");
    const uint64_t k = (*j)[0].get<uint64_t>(), v = (*j)[1].get<uint64_t>(),
                   c = (*j)[2].get<uint64_t>();
    if (v != vertices) return bad(key, *j, "shape[1] = vertices = " + std::to_string(vertices));
    if (c != 3) return bad(key, *j, "shape[2] = 3");
    if (k == 0 || k > 100'000) return bad(key, *j, "shape[0] in [1, 100000]");
    return static_cast<uint32_t>(k);
  }

  Error missing(const std::string& key) const {
    return Error(Errc::kCorrupt, path_ + ": key '" + key + "' is missing");
  }
  Error bad(const std::string& key, const json& value, const std::string& want,
            Errc code = Errc::kCorrupt) const {
    return Error(code, path_ + ": '" + key + "' is " + value.dump() + ", expected " + want);
  }

 private:
  const json& root_;
  const std::string& path_;
};

}  // namespace

Expected<Manifest> parse_manifest(const std::string& text, const std::string& path) {
  const json root = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (root.is_discarded()) return Error(Errc::kCorrupt, path + ": not valid JSON");
  if (!root.is_object()) return Error(Errc::kCorrupt, path + ": not a JSON object");
  const Reader r(root, path);
  Manifest m;
  if (const json* s = find(root, "source"); s != nullptr && s->is_string())
    m.source = s->get<std::string>();

  auto units = r.string("units");
  if (!units) return units.error();
  if (*units != "millimetres" && *units != "millimeters" && *units != "mm")
    return r.bad("units", json(*units), "\"millimetres\"", Errc::kNotSupported);
  for (const char* key : {"identities.dtype", "expressions.dtype"}) {
    if (find(root, key) == nullptr) continue;  // optional; float32 LE is the only one
    auto dtype = r.string(key);
    if (!dtype) return dtype.error();
    if (*dtype != "float32 little-endian")
      return r.bad(key, json(*dtype), "\"float32 little-endian\"", Errc::kNotSupported);
  }

#define MT_TAKE(target, expr)           \
  do {                                  \
    auto taken_ = (expr);               \
    if (!taken_) return taken_.error(); \
    target = std::move(*taken_);        \
  } while (0)
  MT_TAKE(m.vertices, r.count("vertices"));
  MT_TAKE(m.polygons, r.count("polygons"));
  MT_TAKE(m.narrow_vertices, r.count("narrow_face.vertices", m.vertices));
  MT_TAKE(m.narrow_polygons, r.count("narrow_face.polygons", m.polygons));
  MT_TAKE(m.neutral_file, r.file("neutral"));
  MT_TAKE(m.identities.file, r.file("identities.file"));
  MT_TAKE(m.identities.count, r.shape("identities.shape", m.vertices));
  MT_TAKE(m.expressions.file, r.file("expressions.file"));
  MT_TAKE(m.expressions.count, r.shape("expressions.shape", m.vertices));
  MT_TAKE(m.names_file, r.file("expressions.names"));
#undef MT_TAKE
  if (m.vertices == 0) return r.bad("vertices", json(0), "at least 1");
  if (m.narrow_vertices == 0) return r.bad("narrow_face.vertices", json(0), "at least 1");

  const json* lm = find(root, "landmarks68.indices");
  if (lm == nullptr) return r.missing("landmarks68.indices");
  if (!lm->is_array() || lm->size() != kLandmarkCount)
    return Error(Errc::kCorrupt, path + ": 'landmarks68.indices' has " +
                                     std::to_string(lm->is_array() ? lm->size() : 0) +
                                     " entries, expected " + std::to_string(kLandmarkCount));
  for (std::size_t i = 0; i < kLandmarkCount; ++i) {
    const json& e = (*lm)[i];
    if (!e.is_number_unsigned() || e.get<uint64_t>() >= m.vertices) {
      return r.bad("landmarks68.indices[" + std::to_string(i) + "]", e,
                   "a vertex index < vertices = " + std::to_string(m.vertices));
    }
    m.landmarks[i] = static_cast<uint32_t>(e.get<uint64_t>());
  }
  return m;
}

Expected<Manifest> read_manifest(const std::string& dir) {
  const std::string path = join(dir, "manifest.json");
  auto text = read_text_file(path);
  if (!text) return text.error();
  return parse_manifest(*text, path);
}

std::string manifest_json(const Manifest& m) {
  using ojson = nlohmann::ordered_json;
  ojson j;
  j["source"] = m.source;
  j["units"] = "millimetres";
  j["vertices"] = m.vertices;
  j["polygons"] = m.polygons;
  j["narrow_face"] = {
      {"vertices", m.narrow_vertices},
      {"polygons", m.narrow_polygons},
      {"note", "vertices [0, " + std::to_string(m.narrow_vertices) + ") and polygons [0, " +
                   std::to_string(m.narrow_polygons) + ") form the narrow face area"}};
  j["neutral"] = m.neutral_file + " (polygons are mostly quads, 1-based OBJ indices)";
  j["identities"] = {
      {"file", m.identities.file},
      {"shape", {m.identities.count, m.vertices, 3}},
      {"dtype", "float32 little-endian"},
      {"meaning",
       "per-identity-mode vertex offsets from neutral; a random face is neutral + sum_k c_k * "
       "identities[k] with c_k ~ N(0,1)"}};
  j["expressions"] = {
      {"file", m.expressions.file},
      {"shape", {m.expressions.count, m.vertices, 3}},
      {"dtype", "float32 little-endian"},
      {"names", m.names_file + " (ARKit-style blendshape names, same order)"},
      {"meaning",
       "per-blendshape vertex offsets at weight 1; a posed face is identity face + sum_j w_j * "
       "expressions[j], w_j in [0,1]"}};
  j["landmarks68"] = {
      {"indices", m.landmarks},
      {"convention",
       "Multi-PIE 68 points (0-based vertex indices); 48-59 outer lip contour, 60-67 inner lip "
       "contour, 36-47 eye contours, 17-26 brows"}};
  return j.dump(1) + "\n";
}

}  // namespace mt::facekit::detail
