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

namespace mt::facekit {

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

// Reads an OBJ or PLY file. Polygons with more than 3 vertices are split as a fan from their
// first vertex (a quad (a b c d) → (a b c), (a c d), as FaceModel does). Errors name the file:
// kNotFound (missing), kNotSupported (extension), kCorrupt (OpenMesh cannot read it).
// OpenMesh drops faces it cannot add (non-manifold); they are absent from the result.
Expected<Mesh> read_mesh(const std::string& path);

}  // namespace mt::facekit
