// The template reader (read_mesh in inference/mesh/src/mesh_io.cpp, what --template reads): the
// first byte picks the format (even: OBJ through our reader, odd: PLY through OpenMesh), the
// rest is the file. Either a Mesh of finite vertices within kMaxMeshRadiusMm and triangles
// below the vertex count, or a refusal; never a crash.
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "fuzz_util.h"
#include "mt/mesh/mesh_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  const mt::fuzz::InputFile file(data + 1, size - 1, data[0] % 2 == 0 ? ".obj" : ".ply");
  auto mesh = mt::mesh::read_mesh(file.path());
  if (!mesh.ok()) return 0;
  if (mesh->positions.size() % 3 != 0 || mesh->triangles.size() % 3 != 0) std::abort();
  const std::size_t v = mesh->positions.size() / 3;
  for (std::size_t i = 0; i < v; ++i) {
    const float* p = &mesh->positions[3 * i];
    if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2])) std::abort();
    const double r = std::sqrt(double(p[0]) * p[0] + double(p[1]) * p[1] + double(p[2]) * p[2]);
    if (r > mt::mesh::kMaxMeshRadiusMm * (1 + 1e-6)) std::abort();
  }
  for (uint32_t t : mesh->triangles)
    if (t >= v) std::abort();
  return 0;
}
