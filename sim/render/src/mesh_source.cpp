#include "mt/render/mesh_source.h"

#include <algorithm>
#include <filesystem>
#include <system_error>

#include "mt/mesh/mesh_io.h"

namespace mt::render {
namespace {

bool is_mesh_file(const std::filesystem::path& p) {
  std::string ext = p.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return ext == ".ply" || ext == ".obj";
}

}  // namespace

Expected<MeshData> read_mesh_file(const std::string& path) {
  auto mesh = mesh::read_mesh(path);
  if (!mesh) return mesh.error().context("reading mesh " + path);
  if (mesh->triangles.empty())
    return Error(Errc::kBadFormat, "reading mesh " + path + ": it has no faces");
  MeshData out;
  out.positions = std::move(mesh->positions);
  out.triangles = std::move(mesh->triangles);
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
