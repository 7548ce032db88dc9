// The strict OBJ reader (inference/mesh/src/obj_reader.cpp): any bytes are read or refused
// with kCorrupt; what is read has finite coordinates within the radius and face indices below
// the vertex count.
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "fuzz_util.h"
#include "mt/mesh/detail/obj_reader.h"

namespace {

template <typename T>
void check(const mt::Expected<mt::mesh::detail::ObjData<T>>& obj, double max_radius) {
  if (!obj.ok()) {
    if (obj.error().code() != mt::Errc::kCorrupt) std::abort();
    return;
  }
  if (obj->positions.size() % 3 != 0 || obj->offsets.back() != obj->indices.size()) std::abort();
  for (std::size_t v = 0; v < obj->vertex_count(); ++v) {
    const T* p = &obj->positions[3 * v];
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) std::abort();
    const double r = std::sqrt(double(p[0]) * p[0] + double(p[1]) * p[1] + double(p[2]) * p[2]);
    if (r > max_radius * (1 + 1e-6)) std::abort();
  }
  for (uint32_t i : obj->indices)
    if (i >= obj->vertex_count()) std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using mt::mesh::detail::read_obj;
  const mt::fuzz::InputFile file(data, size, ".obj");
  check(read_obj<float>(file.path(), true, 10000.0), 10000.0);
  check(read_obj<double>(file.path(), false), INFINITY);
  return 0;
}
