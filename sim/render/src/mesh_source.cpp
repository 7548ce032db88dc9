#include "mt/render/mesh_source.h"

#include <unistd.h>

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/PolyMesh_ArrayKernelT.hh>
#include <algorithm>
#include <cerrno>
#include <filesystem>
#include <system_error>

#include "mt/core/posix.h"

namespace mt::render {
namespace {

using PolyMesh = OpenMesh::PolyMesh_ArrayKernelT<>;

bool is_mesh_file(const std::filesystem::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == ".ply" || ext == ".obj";
}

}  // namespace

Expected<MeshData> read_mesh_file(const std::string& path) {
  if (::access(path.c_str(), R_OK) != 0)
    return errno_error("access", path, errno).context("reading mesh " + path);
  PolyMesh mesh;
  if (!OpenMesh::IO::read_mesh(mesh, path))
    return Error(Errc::kBadFormat, "reading mesh " + path + ": OpenMesh could not read it");
  MeshData out;
  out.positions.reserve(mesh.n_vertices() * 3);
  for (const auto vh : mesh.vertices()) {
    const auto& p = mesh.point(vh);
    out.positions.insert(out.positions.end(), {p[0], p[1], p[2]});
  }
  out.triangles.reserve(mesh.n_faces() * 6);
  for (const auto fh : mesh.faces()) {
    // A fan from the face's first vertex (the faces of a face mesh are convex quads).
    uint32_t first = 0, prev = 0;
    int k = 0;
    for (const auto vh : mesh.fv_range(fh)) {
      const auto idx = static_cast<uint32_t>(vh.idx());
      if (k == 0)
        first = idx;
      else if (k >= 2)
        out.triangles.insert(out.triangles.end(), {first, prev, idx});
      prev = idx;
      ++k;
    }
  }
  if (out.triangles.empty())
    return Error(Errc::kBadFormat, "reading mesh " + path + ": it has no faces");
  return out;
}

Expected<std::unique_ptr<MeshDirectorySource>> MeshDirectorySource::open(const std::string& dir) {
  std::error_code ec;
  std::vector<std::string> files;
  std::filesystem::directory_iterator it(dir, ec);
  if (ec)
    return Error(ec == std::errc::no_such_file_or_directory ? Errc::kNotFound : Errc::kIo,
                 "mesh folder " + dir + ": " + ec.message());
  for (const auto& entry : it) {
    if (entry.is_regular_file(ec) && is_mesh_file(entry.path()))
      files.push_back(entry.path().string());
  }
  if (files.empty())
    return Error(Errc::kNotFound, "mesh folder " + dir + ": no .ply or .obj files in it");
  std::sort(files.begin(), files.end());
  return std::unique_ptr<MeshDirectorySource>(new MeshDirectorySource(dir, std::move(files)));
}

Status MeshDirectorySource::read(std::size_t index, MeshData* frame) {
  if (index >= files_.size())
    return Error(Errc::kInvalidArgument, describe() + ": frame " + std::to_string(index) +
                                             " out of range (" + std::to_string(files_.size()) +
                                             " frames)");
  auto mesh = read_mesh_file(files_[index]);
  if (!mesh) return mesh.error();
  *frame = std::move(*mesh);
  return Status::Ok();
}

}  // namespace mt::render
