// meshtalk-lab facekit: the face-model folder (DESIGN.md, "Face model and data").
//   meshtalk-lab facekit import CHECKOUT --out DIR [--vertices N] [--narrow-vertices M]
//                          [--identities K] [--expressions FILE] [--landmarks FILE]
//                          [--facekit DIR] [--json]
//   meshtalk-lab facekit info [--facekit DIR] [--topology narrow|full] [--json]
//   meshtalk-lab facekit template --out FILE [--facekit DIR] [--json]
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <limits>
#include <span>
#include <sstream>
#include <string>
#include <vector>

#include "args.h"
#include "commands.h"
#include "lab_commands.h"
#include "mt/core/json.h"
#include "mt/facekit/face_model.h"
#include "mt/facekit/import.h"
#include "mt/inference/blendshapes.h"
#include "mt/mesh/mesh_io.h"

namespace mt::cli {
namespace {

std::string json_array(std::span<const float> values) {
  std::ostringstream out;
  out.precision(std::numeric_limits<float>::max_digits10);
  out << "[";
  for (std::size_t i = 0; i < values.size(); ++i) out << (i ? "," : "") << values[i];
  out << "]";
  return out.str();
}

// Names, one per line; blank lines and surrounding blanks ignored.
Expected<std::vector<std::string>> read_names(const std::string& path) {
  std::ifstream in(path);
  if (!in) return Error(Errc::kNotFound, path + ": cannot open");
  std::vector<std::string> names;
  for (std::string line; std::getline(in, line);) {
    const auto b = line.find_first_not_of(" \t\r");
    if (b == std::string::npos) continue;
    names.push_back(line.substr(b, line.find_last_not_of(" \t\r") - b + 1));
  }
  if (names.empty()) return Error(Errc::kBadFormat, path + ": no names");
  return names;
}

int fail(const std::string& what, const Error& error, bool json) {
  return fail_command("facekit " + what, error, json);
}

int cmd_info(std::span<const std::string> argv) {
  std::string dir_flag, topology_text = "narrow";
  bool json = false;
  Args args("meshtalk-lab facekit info [--facekit DIR] [--topology narrow|full] [--json]",
            "Load and validate a face-model folder; print its counts and the neutral face's\n"
            "bounding box (mm). DIR defaults to MT_FACEKIT, then ../shared/facekit.");
  args.option("--facekit", &dir_flag, "DIR", "face-model folder")
      .choice("--topology", &topology_text, {"narrow", "full"}, "vertices to keep (default narrow)")
      .flag("--json", &json, "print one JSON line on stdout");
  if (auto code = args.parse(argv)) return *code;

  auto dir = facekit::find_facekit_dir(dir_flag);
  if (!dir) return fail("info", dir.error(), json);
  const auto topology = facekit::parse_topology(topology_text);
  const auto t0 = std::chrono::steady_clock::now();
  auto model = facekit::FaceModel::load(*dir, *topology);
  const double load_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  if (!model) return fail("info", model.error(), json);

  float lo[3], hi[3];
  std::fill(lo, lo + 3, std::numeric_limits<float>::infinity());
  std::fill(hi, hi + 3, -std::numeric_limits<float>::infinity());
  const auto p = model->neutral();
  for (std::size_t i = 0; i < p.size(); ++i) {
    lo[i % 3] = std::min(lo[i % 3], p[i]);
    hi[i % 3] = std::max(hi[i % 3], p[i]);
  }
  if (json) {
    JsonObject out;
    out.add("ok", true)
        .add("dir", *dir)
        .add("topology", facekit::topology_name(model->topology()))
        .add("vertices", model->vertex_count())
        .add("full_vertices", model->full_vertex_count())
        .add("polygons", model->polygon_count())
        .add("triangles", model->triangle_count())
        .add("identities", model->identity_count())
        .add("expressions", model->expression_count())
        .add("landmarks", static_cast<uint64_t>(model->landmarks().size()))
        .add_raw("bbox_min_mm", json_array(lo))
        .add_raw("bbox_max_mm", json_array(hi))
        .add("load_ms", load_ms);
    std::cout << out.str() << std::endl;
    return 0;
  }
  std::printf("face model  %s (%s topology, loaded and validated in %.1f ms)\n", dir->c_str(),
              facekit::topology_name(model->topology()), load_ms);
  std::printf("vertices    %u of %u\n", model->vertex_count(), model->full_vertex_count());
  std::printf("polygons    %u (%u triangles)\n", model->polygon_count(), model->triangle_count());
  std::printf("identities  %u modes\n", model->identity_count());
  std::printf("expressions %u (%s ... %s)\n", model->expression_count(),
              model->expression_names().front().c_str(), model->expression_names().back().c_str());
  std::printf("landmarks   %zu\n", model->landmarks().size());
  std::printf(
      "neutral bounding box, mm (x left, y up, z forward):\n"
      "  min %9.3f %9.3f %9.3f\n  max %9.3f %9.3f %9.3f\n",
      lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]);
  return 0;
}

// The neutral face as a mesh file, with the face model's license beside it: the template a
// model ships with (meshtalkd's default: template.ply in the model's folder, mt/daemon/assets.h).
int cmd_template(std::span<const std::string> argv) {
  std::string out, dir_flag;
  bool json = false;
  Args args("meshtalk-lab facekit template --out FILE [--facekit DIR] [--json]",
            "Write the face data meshtalkd reads beside its model, from the face model's narrow\n"
            "topology (the one the models animate): its neutral face as a mesh file, PLY\n"
            "(binary) or OBJ by FILE's extension (the default template, template.ply), and its\n"
            "expression shapes as expressions.bin in FILE's folder (what the blendshape solver\n"
            "fits: mt/inference/blendshapes.h). The face model's license goes beside them\n"
            "(LICENSE.facekit): they are ICT FaceKit's data (MIT).\n"
            "DIR defaults to MT_FACEKIT, then ../shared/facekit.");
  args.option("--out", &out, "FILE", "the mesh file to write", Args::kRequired)
      .option("--facekit", &dir_flag, "DIR", "face-model folder")
      .flag("--json", &json, "print one JSON line on stdout");
  if (auto code = args.parse(argv)) return *code;

  auto dir = facekit::find_facekit_dir(dir_flag);
  if (!dir) return fail("template", dir.error(), json);
  auto model = facekit::FaceModel::load(*dir, facekit::Topology::kNarrow);
  if (!model) return fail("template", model.error(), json);
  const Status written = mesh::write_mesh(out, model->neutral(), model->triangles());
  if (!written.ok()) return fail("template", written.error(), json);
  const std::size_t slash = out.rfind('/');
  const std::string folder = slash == std::string::npos ? std::string() : out.substr(0, slash + 1);
  const std::string license_out = folder + "LICENSE.facekit";
  const std::string expressions_out = folder + "expressions.bin";
  inference::ExpressionBasis basis;
  basis.names = model->expression_names();
  basis.vertex_count = model->vertex_count();
  for (uint32_t j = 0; j < model->expression_count(); ++j) {
    const std::span<const float> e = model->expression_basis(j);
    basis.offsets.insert(basis.offsets.end(), e.begin(), e.end());
  }
  const Status shapes =
      inference::write_expression_basis(expressions_out, basis, "ICT FaceKit at " + *dir);
  if (!shapes.ok()) return fail("template", shapes.error(), json);
  std::ifstream license_in(*dir + "/LICENSE");
  if (!license_in)
    return fail("template",
                Error(Errc::kNotFound, *dir + "/LICENSE: cannot read the face "
                                              "model's license to ship beside it"),
                json);
  std::ofstream license_file(license_out, std::ios::trunc);
  license_file << out.substr(slash == std::string::npos ? 0 : slash + 1)
               << " (the neutral face) and expressions.bin (the expression shapes) are data of "
                  "the ICT FaceKit face model (USC Institute for Creative Technologies), from "
               << *dir << ", under its license:\n\n"
               << license_in.rdbuf();
  license_file.close();
  if (!license_file)
    return fail("template", Error(Errc::kIo, license_out + ": cannot write"), json);
  if (json) {
    JsonObject o;
    o.add("ok", true)
        .add("out", out)
        .add("expressions", expressions_out)
        .add("license", license_out)
        .add("facekit", *dir)
        .add("vertices", model->vertex_count())
        .add("triangles", model->triangle_count());
    std::cout << o.str() << std::endl;
  } else {
    std::printf("wrote %s (%u vertices, %u triangles, from %s), %s (%u shapes) and %s\n",
                out.c_str(), model->vertex_count(), model->triangle_count(), dir->c_str(),
                expressions_out.c_str(), model->expression_count(), license_out.c_str());
  }
  return 0;
}

int cmd_import(std::span<const std::string> argv) {
  std::string checkout, out_dir, landmarks_file, dir_flag, names_file;
  facekit::ImportOptions options;
  bool json = false;
  Args args(
      "meshtalk-lab facekit import CHECKOUT --out DIR [--vertices N] [--narrow-vertices M]\n"
      "                        [--identities K] [--expressions FILE] [--landmarks FILE]\n"
      "                        [--facekit DIR] [--json]",
      "Build a face-model folder (the format of ../shared/facekit) from an original\n"
      "ICT-FaceKit checkout: CHECKOUT/FaceXModel/{generic_neutral_mesh,identity000..,\n"
      "<ARKit name>}.obj. Keeps the first N vertices (the face area), converts cm to mm,\n"
      "stores the shapes as offsets from neutral, then loads the result to validate it.\n"
      "Landmarks (68 vertex indices) come from --landmarks FILE (a manifest.json or 68\n"
      "integers), else from the manifest of the --facekit / MT_FACEKIT / ../shared/facekit\n"
      "folder.");
  args.positional("CHECKOUT", &checkout, "the ICT-FaceKit checkout (or its FaceXModel folder)")
      .option("--out", &out_dir, "DIR", "output folder (created)", Args::kRequired)
      .option("--vertices", &options.face_vertices, "N", "face-area vertices (default 9409)")
      .option("--narrow-vertices", &options.narrow_vertices, "M",
              "narrow-face vertices, M <= N (default 6706)")
      .option("--identities", &options.identity_count, "K", "identity shapes (default 100)")
      .option("--expressions", &names_file, "FILE",
              "expression names to read, one per line (default: the 53 ARKit shapes)")
      .option("--landmarks", &landmarks_file, "FILE", "68 landmark vertex indices")
      .option("--facekit", &dir_flag, "DIR", "folder whose manifest gives the landmarks")
      .flag("--json", &json, "print one JSON summary line on stdout");
  if (auto code = args.parse(argv)) return *code;

  if (!names_file.empty()) {
    auto text = read_names(names_file);
    if (!text) return fail("import", text.error(), json);
    options.expression_names = std::move(*text);
  }
  if (landmarks_file.empty()) {
    auto dir = facekit::find_facekit_dir(dir_flag);
    if (!dir) {
      Error e = dir.error();
      return fail("import",
                  e.context("no --landmarks FILE, and no face-model folder to take "
                            "them from"),
                  json);
    }
    landmarks_file = *dir + "/manifest.json";
  }
  auto landmarks = facekit::read_landmarks(landmarks_file);
  if (!landmarks) return fail("import", landmarks.error(), json);
  options.landmarks = std::move(*landmarks);

  const bool tty = ::isatty(STDERR_FILENO) == 1;
  options.progress = [tty](std::size_t done, std::size_t total, const std::string& path) {
    const std::string name = path.substr(path.find_last_of('/') + 1);
    if (tty) {
      std::fprintf(stderr, "\rimporting %3zu/%zu %-28s", done + 1, total, name.c_str());
      if (done + 1 == total) std::fputc('\n', stderr);
    } else if (done % 25 == 0 || done + 1 == total) {
      std::fprintf(stderr, "importing %zu/%zu %s\n", done + 1, total, name.c_str());
    }
  };
  const auto t0 = std::chrono::steady_clock::now();
  const Status st = facekit::import_ict_facekit(checkout, out_dir, options);
  if (!st.ok()) {
    if (tty) std::fputc('\n', stderr);
    return fail("import", st.error(), json);
  }
  auto model = facekit::FaceModel::load(out_dir, facekit::Topology::kFull);
  if (!model) {
    Error e = model.error();
    return fail("import", e.context("the imported folder does not validate"), json);
  }
  auto narrow = facekit::FaceModel::load(out_dir, facekit::Topology::kNarrow);
  if (!narrow) {
    Error e = narrow.error();
    return fail("import", e.context("the imported folder's narrow face does not validate"), json);
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (json) {
    JsonObject out;
    out.add("ok", true)
        .add("out", out_dir)
        .add("vertices", model->vertex_count())
        .add("polygons", model->polygon_count())
        .add("narrow_vertices", narrow->vertex_count())
        .add("narrow_polygons", narrow->polygon_count())
        .add("identities", model->identity_count())
        .add("expressions", model->expression_count())
        .add("landmarks_from", landmarks_file)
        .add("seconds", seconds);
    std::cout << out.str() << std::endl;
  } else {
    std::printf(
        "wrote %s: %u vertices (%u narrow), %u polygons (%u narrow), %u identities, %u "
        "expressions, landmarks from %s (%.1f s)\n",
        out_dir.c_str(), model->vertex_count(), narrow->vertex_count(), model->polygon_count(),
        narrow->polygon_count(), model->identity_count(), model->expression_count(),
        landmarks_file.c_str(), seconds);
  }
  return 0;
}

}  // namespace

// `args` are the arguments after "facekit". Returns 0 ok, 1 failure, 2 usage error.
int cmd_facekit(std::span<const std::string> args) {
  return run_tool("meshtalk-lab facekit",
                  {{"import", "build a face-model folder from an ICT-FaceKit checkout", cmd_import},
                   {"info", "load and validate a face-model folder, print its counts", cmd_info},
                   {"template",
                    "write the neutral face as the template meshtalkd reads beside its model "
                    "(template.ply)",
                    cmd_template}},
                  args);
}

}  // namespace mt::cli
