// Internal: manifest.json of a face-model folder (format: ../shared/facekit/manifest.json).
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "mt/core/error.h"
#include "mt/facekit/face_model.h"

namespace mt::facekit::detail {

// One basis file: shape [count, vertices, 3], float32 little-endian.
struct BasisSpec {
  std::string file;
  uint32_t count = 0;
};

struct Manifest {
  std::string source;  // provenance line
  uint32_t vertices = 0, polygons = 0;
  uint32_t narrow_vertices = 0, narrow_polygons = 0;
  std::string neutral_file;  // "neutral.obj"
  std::string names_file;    // "expressions.txt"
  BasisSpec identities, expressions;
  std::array<uint32_t, kLandmarkCount> landmarks{};
};

// Parses and checks `text` (the contents of `path`, named in errors): required keys and types,
// units "millimetres", dtype "float32 little-endian", shapes [K, vertices, 3],
// narrow_face.vertices ≤ vertices, narrow_face.polygons ≤ polygons, 68 landmark indices
// < vertices, file names without '/'. kCorrupt / kNotSupported naming the key and the value.
Expected<Manifest> parse_manifest(const std::string& text, const std::string& path);

// Reads <dir>/manifest.json.
Expected<Manifest> read_manifest(const std::string& dir);

// The manifest as JSON text, with the keys (and order) of the shared folder's manifest.json.
std::string manifest_json(const Manifest& m);

}  // namespace mt::facekit::detail
