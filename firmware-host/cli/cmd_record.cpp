// meshtalk record: write each received frame as a mesh file, with the segment's topology.
#include <unistd.h>

#include <cinttypes>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <system_error>

#include "args.h"
#include "commands.h"
#include "frame_stream.h"
#include "mt/core/json.h"
#include "mt/mesh/mesh_io.h"

namespace mt::cli {
namespace {

// The segment's triangles (its topology), for every file.
std::vector<uint32_t> topology(mt_client* client) {
  std::vector<uint32_t> tri(static_cast<std::size_t>(mt_client_triangle_count(client)) * 3);
  (void)mt_client_copy_topology(client, tri.data(), tri.size());  // sized from the client
  return tri;
}

}  // namespace

int cmd_record(std::span<const std::string> argv) {
  std::string name, out_dir, format = "ply";
  uint64_t frames_wanted = 30;
  int timeout_ms = 2000;
  int wait_ms = 0;
  bool json = false;
  Args args(
      "meshtalk record --shm NAME --out DIR [--frames N] [--format ply|obj] [--wait-ms W] [--json]",
      "Write every received frame as DIR/frame_<number>.<format> (PLY binary, or OBJ), with\n"
      "the segment's topology; the files hold the published floats exactly. When the segment\n"
      "carries blendshape weights, DIR/weights.csv gets one row per frame: frame number,\n"
      "capture time (CLOCK_MONOTONIC ns) and each weight, under a header of their names.\n"
      "Creates DIR. Stops after N frames or on SIGINT/SIGTERM.");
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
  std::vector<uint32_t> triangles = topology(s.client());

  uint64_t frames = 0;
  std::size_t vertices = 0;
  std::string failure;
  const std::string csv_path = (std::filesystem::path(out_dir) / "weights.csv").string();
  std::FILE* csv = nullptr;
  auto csv_header = [&] {  // at the start, and again when a new writer brings other names
    if (csv == nullptr) csv = std::fopen(csv_path.c_str(), "w");
    if (csv == nullptr) return false;
    std::fputs("frame,capture_ns", csv);
    for (const std::string& n : s.weight_names()) std::fprintf(csv, ",%s", n.c_str());
    std::fputc('\n', csv);
    return true;
  };
  if (!s.weight_names().empty() && !csv_header()) failure = csv_path + ": cannot write";
  while (failure.empty() && (frames_wanted == 0 || frames < frames_wanted)) {
    Status st = s.next(timeout_ms);
    if (!st.ok()) {
      if (st.code() != Errc::kEndOfStream) failure = st.error().message();
      break;
    }
    if (s.new_writer()) {  // another writer, another topology and weights
      triangles = topology(s.client());
      if (!s.weight_names().empty() && !csv_header()) {
        failure = csv_path + ": cannot write";
        break;
      }
    }
    if (csv != nullptr && !s.weights().empty()) {
      std::fprintf(csv, "%" PRIu64 ",%" PRId64, s.info().frame_number, s.info().capture_ns);
      for (float w : s.weights()) std::fprintf(csv, ",%.9g", static_cast<double>(w));
      std::fputc('\n', csv);
    }
    const auto p = s.positions();
    vertices = p.size() / 3;
    char file[64];
    std::snprintf(file, sizeof file, "frame_%06" PRIu64 ".%s", s.info().frame_number,
                  format.c_str());
    const std::string path = (std::filesystem::path(out_dir) / file).string();
    const Status written = mesh::write_mesh(path, p, triangles);
    if (!written.ok()) {
      failure = written.error().message();
      break;
    }
    ++frames;
  }
  const bool wrote_csv = csv != nullptr;
  if (wrote_csv && std::fclose(csv) != 0 && failure.empty()) failure = csv_path + ": cannot write";
  if (!failure.empty()) std::cerr << "meshtalk record: " << failure << "\n";
  if (json) {
    JsonObject out;
    out.add("shm", name)
        .add("out", out_dir)
        .add("format", format)
        .add("frames", frames)
        .add("vertex_count", static_cast<uint64_t>(vertices))
        .add("triangle_count", static_cast<uint64_t>(triangles.size() / 3))
        .add("weight_count", static_cast<uint64_t>(s.weights().size()))
        .add("weights_csv", wrote_csv ? csv_path : std::string())
        .add("restarts", s.restarts())
        .add("ok", failure.empty());
    std::cout << out.str() << std::endl;
  } else {
    std::cout << "wrote " << frames << " " << format << " files to " << out_dir
              << (wrote_csv ? " and their weights to " + csv_path : std::string()) << "\n";
  }
  return failure.empty() ? 0 : 1;
}

}  // namespace mt::cli
