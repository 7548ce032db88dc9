#include "mt/facekit/face_model.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <unordered_set>

#include "finite.h"
#include "manifest.h"
#include "mt/mesh/detail/file_util.h"
#include "mt/mesh/detail/obj_reader.h"

namespace mt::facekit {

// The whole-file helpers and the OBJ reader of mt::mesh (mt/mesh/detail/).
namespace detail {
using namespace ::mt::mesh::detail;  // NOLINT
}  // namespace detail

const char* topology_name(Topology topology) {
  return topology == Topology::kFull ? "full" : "narrow";
}

Expected<Topology> parse_topology(std::string_view text) {
  if (text == "narrow") return Topology::kNarrow;
  if (text == "full") return Topology::kFull;
  return Error(Errc::kInvalidArgument,
               "topology '" + std::string(text) + "': expected narrow or full");
}

std::span<const float> FaceModel::identity_basis(uint32_t k) const {
  assert(k < identity_count_);
  return std::span<const float>(identities_.get() + k * basis_stride_,
                                std::size_t{vertex_count_} * 3);
}

std::span<const float> FaceModel::expression_basis(uint32_t j) const {
  assert(j < names_.size());
  return std::span<const float>(expressions_.get() + j * basis_stride_,
                                std::size_t{vertex_count_} * 3);
}

Expected<uint32_t> FaceModel::expression_index(std::string_view name) const {
  for (std::size_t j = 0; j < names_.size(); ++j) {
    if (names_[j] == name) return static_cast<uint32_t>(j);
  }
  return Error(Errc::kNotFound, "no expression '" + std::string(name) + "' among the " +
                                    std::to_string(names_.size()) + " in " + dir_);
}

// Builds a FaceModel from a folder; the one friend that fills its members.
class FaceModelLoader {
 public:
  static Expected<FaceModel> load(const std::string& dir, Topology topology);
};

namespace {

using detail::join;

Error corrupt(const std::string& what) { return Error(Errc::kCorrupt, what); }

// The names in expressions.txt: one per line, surrounding blanks and a trailing empty line
// ignored. Each non-empty and unique.
Expected<std::vector<std::string>> read_names(const std::string& path) {
  auto text = detail::read_text_file(path);
  if (!text) return text.error();
  std::vector<std::string> names;
  std::unordered_set<std::string> seen;
  std::size_t start = 0, line_no = 0;
  std::vector<std::string> lines;
  while (start <= text->size()) {
    std::size_t end = text->find('\n', start);
    if (end == std::string::npos) end = text->size();
    std::string line = text->substr(start, end - start);
    start = end + 1;
    const auto b = line.find_first_not_of(" \t\r");
    const auto e = line.find_last_not_of(" \t\r");
    lines.push_back(b == std::string::npos ? std::string() : line.substr(b, e - b + 1));
  }
  while (!lines.empty() && lines.back().empty()) lines.pop_back();
  for (const auto& name : lines) {
    ++line_no;
    if (name.empty()) return corrupt(path + ":" + std::to_string(line_no) + ": empty name");
    if (!seen.insert(name).second)
      return corrupt(path + ":" + std::to_string(line_no) + ": duplicate name '" + name + "'");
    names.push_back(name);
  }
  return names;
}

// Maps a basis file of shape [count, full_v, 3]. Rejects non-finite values.
Expected<std::shared_ptr<const float>> read_basis(const std::string& path,
                                                  const detail::BasisSpec& spec, uint32_t full_v) {
  const std::string shape_text =
      "[" + std::to_string(spec.count) + ", " + std::to_string(full_v) + ", 3]";
  const std::size_t count = std::size_t{spec.count} * full_v * 3;
  auto values = detail::map_f32_file(path, count, shape_text);
  if (!values) return values.error();
  const float* v = values->get();
  if (detail::all_finite(v, count)) return values;
  for (std::size_t i = 0; i < count; ++i) {
    if (!std::isfinite(v[i])) {
      return corrupt(path + ": value " + std::to_string(i) + " (mode " +
                     std::to_string(i / (std::size_t{full_v} * 3)) + ", vertex " +
                     std::to_string(i / 3 % full_v) + ") is not finite");
    }
  }
  return values;
}

}  // namespace

Expected<FaceModel> FaceModelLoader::load(const std::string& dir, Topology topology) {
  auto manifest = detail::read_manifest(dir);
  if (!manifest) return manifest.error();
  const detail::Manifest& m = *manifest;

  const std::string neutral_path = join(dir, m.neutral_file);
  auto obj = detail::read_obj<float>(neutral_path, true);
  if (!obj) return obj.error();
  if (obj->vertex_count() != m.vertices) {
    return corrupt(neutral_path + ": " + std::to_string(obj->vertex_count()) +
                   " vertices, but manifest.json says vertices = " + std::to_string(m.vertices));
  }
  if (obj->polygon_count() != m.polygons) {
    return corrupt(neutral_path + ": " + std::to_string(obj->polygon_count()) +
                   " polygons, but manifest.json says polygons = " + std::to_string(m.polygons));
  }
  for (std::size_t p = 0; p < obj->polygon_count(); ++p) {
    const auto first = obj->indices.begin() + obj->offsets[p];
    const auto last = obj->indices.begin() + obj->offsets[p + 1];
    std::vector<uint32_t> sorted(first, last);
    std::sort(sorted.begin(), sorted.end());
    if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end())
      return corrupt(neutral_path + ": polygon " + std::to_string(p + 1) +
                     " uses a vertex twice (degenerate)");
  }

  FaceModel model;
  model.dir_ = dir;
  model.topology_ = topology;
  model.full_vertex_count_ = m.vertices;
  const uint32_t v = topology == Topology::kFull ? m.vertices : m.narrow_vertices;
  model.vertex_count_ = v;

  // Polygons of the topology, triangulated as a fan from each polygon's first vertex.
  uint32_t polygons = 0;
  model.triangles_.reserve(obj->indices.size() * 2);
  for (std::size_t p = 0; p < obj->polygon_count(); ++p) {
    const uint32_t* idx = obj->indices.data() + obj->offsets[p];
    const uint32_t n = obj->offsets[p + 1] - obj->offsets[p];
    if (*std::max_element(idx, idx + n) >= v) continue;
    ++polygons;
    for (uint32_t i = 1; i + 1 < n; ++i) {
      model.triangles_.insert(model.triangles_.end(), {idx[0], idx[i], idx[i + 1]});
    }
  }
  if (topology == Topology::kNarrow && polygons != m.narrow_polygons) {
    return corrupt(neutral_path + ": " + std::to_string(polygons) +
                   " polygons lie within the first " + std::to_string(v) +
                   " vertices, but manifest.json says narrow_face.polygons = " +
                   std::to_string(m.narrow_polygons));
  }
  model.polygon_count_ = polygons;
  model.triangles_.shrink_to_fit();
  obj->positions.resize(std::size_t{v} * 3);
  model.neutral_ = std::move(obj->positions);

  const std::string names_path = join(dir, m.names_file);
  auto names = read_names(names_path);
  if (!names) return names.error();
  if (names->size() != m.expressions.count) {
    return corrupt(names_path + ": " + std::to_string(names->size()) +
                   " names, but manifest.json says expressions.shape[0] = " +
                   std::to_string(m.expressions.count));
  }
  model.names_ = std::move(*names);

  for (std::size_t i = 0; i < kLandmarkCount; ++i) {
    if (m.landmarks[i] >= v) {
      return corrupt(join(dir, "manifest.json") + ": landmarks68.indices[" + std::to_string(i) +
                     "] = " + std::to_string(m.landmarks[i]) + " is not below the " +
                     topology_name(topology) + " topology's " + std::to_string(v) + " vertices");
    }
    model.landmarks_[i] = m.landmarks[i];
  }

  // The bases stay as mapped: mode k of the topology is the first V×3 floats of the file's
  // mode k, at a stride of full_vertex_count × 3.
  model.basis_stride_ = std::size_t{m.vertices} * 3;
  auto identities = read_basis(join(dir, m.identities.file), m.identities, m.vertices);
  if (!identities) return identities.error();
  model.identities_ = std::move(*identities);
  model.identity_count_ = m.identities.count;
  auto expressions = read_basis(join(dir, m.expressions.file), m.expressions, m.vertices);
  if (!expressions) return expressions.error();
  model.expressions_ = std::move(*expressions);
  return model;
}

Expected<FaceModel> FaceModel::load(const std::string& dir, Topology topology) {
  return FaceModelLoader::load(dir, topology);
}

}  // namespace mt::facekit
