// Internal: a strict, fast reader for the OBJ subset the face data uses ("v x y z" and
// "f i j k ..." with i, i/t, i/t/n or i//n references, 1-based or negative). Everything else
// (vt, vn, g, s, o, usemtl, mtllib, comments) is skipped. Coordinates parse with
// std::from_chars, correctly rounded to T, so a float read gives the nearest float to the text.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "mt/core/error.h"

namespace mt::mesh::detail {

template <typename T>
struct ObjData {
  std::vector<T> positions;          // V×3
  std::vector<uint32_t> indices;     // 0-based; polygon p is indices[offsets[p], offsets[p+1])
  std::vector<uint32_t> offsets{0};  // polygon_count() + 1 entries
  std::size_t vertex_count() const { return positions.size() / 3; }
  std::size_t polygon_count() const { return offsets.size() - 1; }
};

// Reads `path`. With faces = false, "f" lines are skipped (for shapes whose topology is that
// of another file). Errors: kNotFound / kIo from reading; kCorrupt "<path>:<line>:<column>:
// ..." (1-based) at the first of: a control byte (a binary file, not OBJ text), a coordinate
// that is not a number, beyond the range of T or not finite (nan, inf), a vertex farther than
// `max_radius` from the origin (in the file's unit), a malformed face reference, a polygon of fewer than 3
// vertices, or a reference to a vertex the file does not have.
template <typename T>
Expected<ObjData<T>> read_obj(const std::string& path, bool faces,
                              double max_radius = std::numeric_limits<double>::infinity());

extern template Expected<ObjData<float>> read_obj<float>(const std::string&, bool, double);
extern template Expected<ObjData<double>> read_obj<double>(const std::string&, bool, double);

}  // namespace mt::mesh::detail
