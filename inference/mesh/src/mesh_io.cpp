#include "mt/mesh/mesh_io.h"

// OpenMesh's PropertyT::push_back() copies a default-constructed (uninitialised) VectorT;
// with sanitizers GCC 12 flags that inside OpenMesh's headers. Not our code to fix.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#pragma GCC diagnostic pop

#include <algorithm>
#include <cctype>
#include <cmath>
#include <exception>
#include <filesystem>
#include <limits>
#include <sstream>
#include <system_error>
#include <vector>

#include "mt/core/posix.h"
#include "mt/mesh/detail/obj_reader.h"
#include "ply_check.h"

namespace mt::mesh {
namespace {

using OmMesh = OpenMesh::TriMesh_ArrayKernelT<>;  // float points

// ".obj" / ".ply" (lower case) or an error naming the path.
Expected<std::string> mesh_extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".obj" || ext == ".ply") return ext;
  return Error(Errc::kNotSupported,
               path + ": mesh format '" + ext + "' not supported (use .obj or .ply)");
}

}  // namespace

Status write_mesh(const std::string& path, std::span<const float> positions,
                  std::span<const uint32_t> triangles, const MeshWriteOptions& options) {
  auto ext = mesh_extension(path);
  if (!ext) return ext.error();
  if (positions.size() % 3 != 0 || triangles.size() % 3 != 0) {
    return Error(Errc::kInvalidArgument,
                 path + ": " + std::to_string(positions.size()) + " coordinates and " +
                     std::to_string(triangles.size()) + " indices; both must be multiples of 3");
  }
  const std::size_t v = positions.size() / 3;
  if (v > static_cast<std::size_t>(std::numeric_limits<int>::max()))
    return Error(Errc::kInvalidArgument, path + ": too many vertices for OpenMesh");
  for (std::size_t i = 0; i < triangles.size(); ++i) {
    if (triangles[i] >= v) {
      return Error(Errc::kInvalidArgument, path + ": triangle " + std::to_string(i / 3) +
                                               " refers to vertex " + std::to_string(triangles[i]) +
                                               " of " + std::to_string(v));
    }
  }
  try {
    OmMesh mesh;
    mesh.reserve(v, triangles.size(), triangles.size() / 3);
    for (std::size_t i = 0; i < v; ++i)
      mesh.add_vertex(OmMesh::Point(positions[3 * i], positions[3 * i + 1], positions[3 * i + 2]));
    std::size_t refused = 0;
    for (std::size_t t = 0; t < triangles.size(); t += 3) {
      const auto h = [&](std::size_t k) {
        return OmMesh::VertexHandle(static_cast<int>(triangles[t + k]));
      };
      if (!mesh.add_face(h(0), h(1), h(2)).is_valid()) ++refused;
    }
    if (refused > 0) {
      return Error(Errc::kInvalidArgument,
                   path + ": " + std::to_string(refused) + " of " +
                       std::to_string(triangles.size() / 3) +
                       " triangles are degenerate or non-manifold; OpenMesh cannot store "
                       "them");
    }
    OpenMesh::IO::Options opt = OpenMesh::IO::Options::Default;
    if (*ext == ".ply" && !options.ascii_ply) {
      opt += OpenMesh::IO::Options::Binary;
      opt += OpenMesh::IO::Options::LSB;
    }
    if (!OpenMesh::IO::write_mesh(mesh, path, opt, std::numeric_limits<float>::max_digits10)) {
      return Error(Errc::kIo, path + ": OpenMesh could not write the file");
    }
  } catch (const std::exception& e) {
    return Error(Errc::kInternal, path + ": OpenMesh: " + e.what());
  }
  return Status::Ok();
}

Expected<Mesh> read_mesh(const std::string& path) {
  auto ext = mesh_extension(path);
  if (!ext) return ext.error();
  MT_RETURN_IF_ERROR(check_regular_file(path, "mesh file"));
  if (*ext == ".obj") {
    // Not OpenMesh: it skips a `v` line it cannot parse, and reads nan and inf.
    auto obj = detail::read_obj<float>(path, true, kMaxMeshRadiusMm);
    if (!obj) return obj.error();
    Mesh out;
    out.positions = std::move(obj->positions);
    for (std::size_t p = 0; p < obj->polygon_count(); ++p) {
      const uint32_t b = obj->offsets[p], e = obj->offsets[p + 1];
      for (uint32_t i = b + 1; i + 1 < e; ++i)
        out.triangles.insert(out.triangles.end(),
                             {obj->indices[b], obj->indices[i], obj->indices[i + 1]});
    }
    return out;
  }
  MT_RETURN_IF_ERROR(detail::check_ply(path));
  Mesh out;
  try {
    OmMesh mesh;
    OpenMesh::IO::Options opt = OpenMesh::IO::Options::Default;
    if (!OpenMesh::IO::read_mesh(mesh, path, opt)) {
      return Error(Errc::kCorrupt, path + ": OpenMesh could not read it as " + ext->substr(1));
    }
    out.positions.reserve(mesh.n_vertices() * 3);
    for (const auto vh : mesh.vertices()) {
      const auto& p = mesh.point(vh);
      const std::string which = path + ": vertex " + std::to_string(vh.idx() + 1) + " (1-based)";
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
        return Error(Errc::kCorrupt, which + " has a coordinate that is not finite");
      const double r =
          std::sqrt(static_cast<double>(p[0]) * p[0] + static_cast<double>(p[1]) * p[1] +
                    static_cast<double>(p[2]) * p[2]);
      if (r > kMaxMeshRadiusMm) {
        std::ostringstream o;
        o << which << " is " << r << " mm from the origin, beyond the " << kMaxMeshRadiusMm
          << " mm bound";
        return Error(Errc::kCorrupt, o.str());
      }
      out.positions.insert(out.positions.end(), {p[0], p[1], p[2]});
    }
    out.triangles.reserve(mesh.n_faces() * 3);
    for (const auto fh : mesh.faces()) {
      for (const auto vh : mesh.fv_range(fh))
        out.triangles.push_back(static_cast<uint32_t>(vh.idx()));
    }
  } catch (const std::exception& e) {
    return Error(Errc::kInternal, path + ": OpenMesh: " + e.what());
  }
  return out;
}

}  // namespace mt::mesh
