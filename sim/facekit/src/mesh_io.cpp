#include "mt/facekit/mesh_io.h"

// OpenMesh's PropertyT::push_back() copies a default-constructed (uninitialised) VectorT;
// with sanitizers GCC 12 flags that inside OpenMesh's headers. Not our code to fix.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#pragma GCC diagnostic pop

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <exception>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <system_error>
#include <vector>

#include "obj_reader.h"

namespace mt::facekit {
namespace {

using OmMesh = OpenMesh::TriMesh_ArrayKernelT<>;  // float points

// ".obj" / ".ply" (lower case) or an error naming the path.
Expected<std::string> mesh_extension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".obj" || ext == ".ply") return ext;
  return make_error(Errc::kNotSupported,
                    path + ": mesh format '" + ext + "' not supported (use .obj or .ply)");
}

bool is_ply_type(const std::string& t) {
  static const char* const kTypes[] = {"char",  "uchar",  "short",  "ushort", "int",    "uint",
                                       "float", "double", "int8",   "uint8",  "int16",  "uint16",
                                       "int32", "uint32", "float32", "float64"};
  return std::any_of(std::begin(kTypes), std::end(kTypes), [&](const char* k) { return t == k; });
}

// The PLY header, checked before OpenMesh sees the file (found by fuzzing,
// tests/fuzz/fuzz_template.cpp): OpenMesh loops forever on some malformed property lines, and
// reserves memory for the declared counts before reading a byte of the body ("element vertex
// 400000000" in a 300-byte file asked for 38 GB). So: "ply", a format line, then only comment,
// obj_info, element NAME COUNT and (after an element) property TYPE NAME / property list TYPE
// TYPE NAME lines of printable ASCII up to end_header (OpenMesh crashes on a property before
// the first element); every element takes at least one byte of the body, so a count above the
// file's size is forged. kCorrupt naming the line (1-based).
Status check_ply_header(const std::string& path) {
  std::error_code ec;
  const uintmax_t size = std::filesystem::file_size(path, ec);
  if (ec) return make_error(Errc::kIo, path + ": " + ec.message());
  std::ifstream in(path, std::ios::binary);
  std::string line;
  bool in_element = false;
  for (int number = 1; std::getline(in, line); ++number) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    auto bad = [&](const std::string& why) {
      return make_error(Errc::kCorrupt,
                        path + ":" + std::to_string(number) + ": PLY header: " + why);
    };
    if (std::any_of(line.begin(), line.end(), [](char c) {
          const auto u = static_cast<unsigned char>(c);
          return u > 0x7e || (u < 0x20 && u != '\t');
        }))
      return bad("a control byte or one above ASCII");
    std::istringstream words(line);
    std::vector<std::string> w;
    for (std::string word; words >> word;) w.push_back(word);
    const std::string first = w.empty() ? "" : w[0];
    if (number == 1) {
      if (line != "ply") return bad("the file does not start with 'ply'");
      continue;
    }
    if (number == 2) {
      if (w.size() != 3 || first != "format" || w[2] != "1.0" ||
          (w[1] != "ascii" && w[1] != "binary_little_endian" && w[1] != "binary_big_endian"))
        return bad("expected 'format ascii|binary_little_endian|binary_big_endian 1.0'");
      continue;
    }
    if (first == "end_header" && w.size() == 1) return Status::Ok();
    if (first == "comment" || first == "obj_info") continue;
    if (first == "element") {
      uintmax_t n = 0;
      const std::string count = w.size() == 3 ? w[2] : "";
      const auto r = std::from_chars(count.data(), count.data() + count.size(), n);
      if (r.ec != std::errc() || r.ptr != count.data() + count.size())
        return bad("expected 'element NAME COUNT'");
      if (n > size)
        return bad("declares " + count + " " + w[1] + " elements, more than the file's " +
                   std::to_string(size) + " bytes can hold");
      in_element = true;
      continue;
    }
    if (first == "property") {
      if (!in_element) return bad("a property before the first element");  // OpenMesh: SIGSEGV
      if ((w.size() == 3 && is_ply_type(w[1])) ||
          (w.size() == 5 && w[1] == "list" && is_ply_type(w[2]) && is_ply_type(w[3])))
        continue;
      return bad("expected 'property TYPE NAME' or 'property list TYPE TYPE NAME'");
    }
    return bad("unknown line '" + line.substr(0, 40) + "'");
  }
  return make_error(Errc::kCorrupt, path + ": PLY header without end_header");
}

}  // namespace

Status write_mesh(const std::string& path, std::span<const float> positions,
                  std::span<const uint32_t> triangles, const MeshWriteOptions& options) {
  auto ext = mesh_extension(path);
  if (!ext) return ext.error();
  if (positions.size() % 3 != 0 || triangles.size() % 3 != 0) {
    return make_error(Errc::kInvalidArgument, path + ": " + std::to_string(positions.size()) +
                                                  " coordinates and " +
                                                  std::to_string(triangles.size()) +
                                                  " indices; both must be multiples of 3");
  }
  const std::size_t v = positions.size() / 3;
  if (v > static_cast<std::size_t>(std::numeric_limits<int>::max()))
    return make_error(Errc::kInvalidArgument, path + ": too many vertices for OpenMesh");
  for (std::size_t i = 0; i < triangles.size(); ++i) {
    if (triangles[i] >= v) {
      return make_error(Errc::kInvalidArgument,
                        path + ": triangle " + std::to_string(i / 3) + " refers to vertex " +
                            std::to_string(triangles[i]) + " of " + std::to_string(v));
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
      return make_error(Errc::kInvalidArgument,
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
      return make_error(Errc::kIo, path + ": OpenMesh could not write the file");
    }
  } catch (const std::exception& e) {
    return make_error(Errc::kInternal, path + ": OpenMesh: " + e.what());
  }
  return Status::Ok();
}

Expected<Mesh> read_mesh(const std::string& path) {
  auto ext = mesh_extension(path);
  if (!ext) return ext.error();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    return make_error(Errc::kNotFound, path + ": no such file");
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
  MT_RETURN_IF_ERROR(check_ply_header(path));
  Mesh out;
  try {
    OmMesh mesh;
    OpenMesh::IO::Options opt = OpenMesh::IO::Options::Default;
    if (!OpenMesh::IO::read_mesh(mesh, path, opt)) {
      return make_error(Errc::kCorrupt, path + ": OpenMesh could not read it as " + ext->substr(1));
    }
    out.positions.reserve(mesh.n_vertices() * 3);
    for (const auto vh : mesh.vertices()) {
      const auto& p = mesh.point(vh);
      const std::string which = path + ": vertex " + std::to_string(vh.idx() + 1) + " (1-based)";
      if (!std::isfinite(p[0]) || !std::isfinite(p[1]) || !std::isfinite(p[2]))
        return make_error(Errc::kCorrupt, which + " has a coordinate that is not finite");
      const double r = std::sqrt(static_cast<double>(p[0]) * p[0] +
                                 static_cast<double>(p[1]) * p[1] +
                                 static_cast<double>(p[2]) * p[2]);
      if (r > kMaxMeshRadiusMm) {
        std::ostringstream o;
        o << which << " is " << r << " mm from the origin, beyond the " << kMaxMeshRadiusMm
          << " mm bound";
        return make_error(Errc::kCorrupt, o.str());
      }
      out.positions.insert(out.positions.end(), {p[0], p[1], p[2]});
    }
    out.triangles.reserve(mesh.n_faces() * 3);
    for (const auto fh : mesh.faces()) {
      for (const auto vh : mesh.fv_range(fh))
        out.triangles.push_back(static_cast<uint32_t>(vh.idx()));
    }
  } catch (const std::exception& e) {
    return make_error(Errc::kInternal, path + ": OpenMesh: " + e.what());
  }
  return out;
}

}  // namespace mt::facekit
