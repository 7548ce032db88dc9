// meshtalk record: write each received frame as a mesh file, with the segment's topology.
#include <unistd.h>

#include <OpenMesh/Core/IO/MeshIO.hh>
#include <OpenMesh/Core/Mesh/TriMesh_ArrayKernelT.hh>
#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <limits>
#include <system_error>

#include "args.h"
#include "commands.h"
#include "frame_stream.h"
#include "mt/core/json.h"

namespace mt::cli {
namespace {

using Mesh = OpenMesh::TriMesh_ArrayKernelT<>;

// The segment's vertices (positions filled per frame) and triangles. Returns the number of
// triangles OpenMesh refused (non-manifold), which the files then lack.
std::size_t build_mesh(mt_client* client, Mesh* mesh) {
  const uint32_t v = mt_client_vertex_count(client);
  std::vector<uint32_t> tri(static_cast<std::size_t>(mt_client_triangle_count(client)) * 3);
  (void)mt_client_copy_topology(client, tri.data(), tri.size());  // sized from the client
  std::vector<Mesh::VertexHandle> handles(v);
  for (uint32_t i = 0; i < v; ++i) handles[i] = mesh->add_vertex(Mesh::Point(0, 0, 0));
  std::size_t refused = 0;
  for (std::size_t t = 0; t + 2 < tri.size(); t += 3) {
    if (!mesh->add_face(handles[tri[t]], handles[tri[t + 1]], handles[tri[t + 2]]).is_valid())
      ++refused;
  }
  return refused;
}

}  // namespace

int cmd_record(std::span<const std::string> argv) {
  std::string name, out_dir, format = "ply";
  uint64_t frames_wanted = 30;
  int timeout_ms = 2000;
  int wait_ms = 0;
  bool json = false;
  Args args("meshtalk record --shm NAME --out DIR [--frames N] [--format ply|obj] [--wait-ms W] [--json]",
            "Write every received frame as DIR/frame_<number>.<format> (OpenMesh), using the\n"
            "segment's topology. Creates DIR. Stops after N frames or on SIGINT/SIGTERM.");
  args.option("--shm", &name, "NAME", "segment name, e.g. /meshtalk", Args::kRequired)
      .option("--out", &out_dir, "DIR", "output folder (created if missing)", Args::kRequired)
      .option("--frames", &frames_wanted, "N", "frames to record (default 30; 0: until a signal)")
      .choice("--format", &format, {"ply", "obj"}, "mesh file format (default ply)")
      .option("--timeout-ms", &timeout_ms, "T",
              "fail when no frame arrives for T ms (default 2000)")
      .option("--wait-ms", &wait_ms, "W",
              "wait up to W ms for the segment to appear (default 0: fail at once)")
      .flag("--json", &json, "print one JSON summary line on stdout at the end");
  if (auto code = args.parse(argv)) return *code;

  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  if (ec || !std::filesystem::is_directory(out_dir)) {
    std::cerr << "meshtalk record: cannot create output folder " << out_dir << ": "
              << (ec ? ec.message() : "not a folder") << "\n";
    return 1;
  }
  if (::access(out_dir.c_str(), W_OK) != 0) {
    std::cerr << "meshtalk record: output folder " << out_dir << " is not writable\n";
    return 1;
  }

  install_stop_signals();
  auto stream = FrameStream::open(name, wait_ms);
  if (!stream) {
    std::cerr << "meshtalk record: " << stream.error().message() << "\n";
    return 1;
  }
  FrameStream& s = **stream;
  Mesh mesh;
  std::size_t refused = build_mesh(s.client(), &mesh);
  if (refused > 0)
    std::cerr << "meshtalk record: OpenMesh refused " << refused
              << " non-manifold triangles; the files lack them\n";

  uint64_t frames = 0;
  std::string failure;
  while (frames_wanted == 0 || frames < frames_wanted) {
    Status st = s.next(timeout_ms);
    if (!st.ok()) {
      if (st.code() != Errc::kEndOfStream) failure = st.error().message();
      break;
    }
    if (s.new_writer()) {  // another writer may have another topology
      mesh.clear();
      refused = build_mesh(s.client(), &mesh);
    }
    const auto p = s.positions();
    for (std::size_t i = 0; i < mesh.n_vertices(); ++i) {
      mesh.set_point(Mesh::VertexHandle(static_cast<int>(i)),
                     Mesh::Point(p[3 * i], p[3 * i + 1], p[3 * i + 2]));
    }
    char file[64];
    std::snprintf(file, sizeof file, "frame_%06" PRIu64 ".%s", s.info().frame_number,
                  format.c_str());
    const std::string path = (std::filesystem::path(out_dir) / file).string();
    // max_digits10: the text files hold the published floats exactly.
    if (!OpenMesh::IO::write_mesh(mesh, path, OpenMesh::IO::Options::Default,
                                  std::numeric_limits<float>::max_digits10)) {
      failure = "could not write " + path;
      break;
    }
    ++frames;
  }
  if (!failure.empty()) std::cerr << "meshtalk record: " << failure << "\n";
  if (json) {
    JsonObject out;
    out.add("shm", name)
        .add("out", out_dir)
        .add("format", format)
        .add("frames", frames)
        .add("vertex_count", static_cast<uint64_t>(mesh.n_vertices()))
        .add("triangle_count", static_cast<uint64_t>(mesh.n_faces()))
        .add("restarts", s.restarts())
        .add("ok", failure.empty());
    std::cout << out.str() << std::endl;
  } else {
    std::cout << "wrote " << frames << " " << format << " files to " << out_dir << "\n";
  }
  return failure.empty() ? 0 : 1;
}

}  // namespace mt::cli
