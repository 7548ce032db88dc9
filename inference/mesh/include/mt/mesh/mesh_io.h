// Triangle-mesh files through OpenMesh: OBJ and PLY, chosen by the path's extension
// (".obj" / ".ply", any case). Positions are float32, in whatever unit the caller uses (the
// face model's are mm); triangles are 0-based vertex indices, 3 per triangle, wound as given.
//
// Exactness: PLY (binary little-endian, the default, or ASCII) and OBJ are written with
// enough digits (max_digits10) that read_mesh() gives back the same floats bit for bit, the
// same vertex order and the same triangles.
//
// Thread-safety: calls on different paths may run concurrently.
#pragma once

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "mt/core/error.h"

namespace mt::mesh {

struct Mesh {
  std::vector<float> positions;     // V×3
  std::vector<uint32_t> triangles;  // T×3, each < V
};

struct MeshWriteOptions {
  bool ascii_ply = false;  // PLY only: ASCII instead of binary little-endian (OBJ is text)
};

// Writes `positions` (V×3) and `triangles` (T×3, each < V) to `path`, replacing it.
// kInvalidArgument: sizes not multiples of 3, an index ≥ V, or a triangle that OpenMesh
// cannot store (a non-manifold edge or vertex; the message counts them). kNotSupported: an
// extension other than .obj / .ply. kIo naming the path when the file cannot be written.
Status write_mesh(const std::string& path, std::span<const float> positions,
                  std::span<const uint32_t> triangles, const MeshWriteOptions& options = {});

// The farthest a vertex read by read_mesh() may lie from the origin: 10 m, in the files'
// unit, millimetres (face_model.h, "Units and frame"; the face data's head spans about
// 300 mm). Room for any placement of a head, while a stray 1e38 is refused instead of
// animated out of every frame.
inline constexpr double kMaxMeshRadiusMm = 10000.0;

// Reads an OBJ or PLY file, which it does not trust (a --template may come from anywhere).
// Polygons with more than 3 vertices are split as a fan from their first vertex (a quad
// (a b c d) → (a b c), (a c d), as FaceModel does). Errors name the file: kNotFound
// (missing), kNotSupported (extension), kCorrupt: an OBJ is read by our strict reader, which
// names the line and column (1-based) of the first bad line — a coordinate that is not a
// number or not finite, a vertex beyond kMaxMeshRadiusMm, a bad face reference, binary data;
// a PLY is read by OpenMesh (kCorrupt if it cannot), then every vertex is checked the same
// way and the first bad one named by its 1-based number. OpenMesh drops the PLY faces it
// cannot add (non-manifold); they are absent from the result.
Expected<Mesh> read_mesh(const std::string& path);

}  // namespace mt::mesh
