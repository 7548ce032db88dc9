// meshtalk-lab blendshapes: how well the blendshape solver (mt/inference/blendshapes.h) gives
// back the weights of a dataset split's true meshes, how close its recomposed meshes come, how
// long a frame takes, and, with a model, how close the recomposition of the model's own meshes
// comes to them (issue 20's goals).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "args.h"
#include "frame_stream.h"
#include "lab_commands.h"
#include "model_io.h"
#include "mt/core/stats.h"
#include "mt/inference/blendshapes.h"
#include "mt/render/camera.h"
#include "mt/render/image.h"
#include "mt/render/png.h"
#include "mt/render/renderer.h"
#include "progress.h"

namespace mt::cli {
namespace {

using inference::BlendshapeSolver;
using nlohmann::json;

struct Options {
  std::string data, model, expressions, facekit, picture;
  uint32_t max_sequences = 0;
  uint32_t max_vertices = inference::BlendshapeSolverOptions{}.max_vertices;
  int max_sweeps = inference::BlendshapeSolverOptions{}.max_sweeps;
  double smoothing = 0;
  bool json = false;
};

// Mesh distances of one frame: mean over all vertices, max over the lips (mm).
struct Distance {
  double sum_mean = 0, sum_lip = 0;
  int64_t frames = 0;
  void add(std::span<const float> a, std::span<const float> b, std::span<const uint32_t> lips) {
    const std::size_t v = a.size() / 3;
    auto d = [&](std::size_t i) {
      return std::hypot(a[3 * i] - b[3 * i], a[3 * i + 1] - b[3 * i + 1],
                        a[3 * i + 2] - b[3 * i + 2]);
    };
    double s = 0, lip = 0;
    for (std::size_t i = 0; i < v; ++i) s += d(i);
    for (uint32_t i : lips) lip = std::max<double>(lip, d(i));
    sum_mean += s / static_cast<double>(v);
    sum_lip += lip;
    ++frames;
  }
  json to_json() const {
    const double n = frames > 0 ? static_cast<double>(frames) : 1.0;
    return {{"vertex_error_mm", sum_mean / n}, {"lip_error_mm", sum_lip / n}, {"frames", frames}};
  }
};

Expected<inference::ExpressionBasis> basis_of(const Options& o, const facekit::FaceModel& face) {
  if (!o.expressions.empty()) return inference::read_expression_basis(o.expressions);
  inference::ExpressionBasis b;
  b.names = face.expression_names();
  b.vertex_count = face.vertex_count();
  for (uint32_t j = 0; j < face.expression_count(); ++j) {
    const auto e = face.expression_basis(j);
    b.offsets.insert(b.offsets.end(), e.begin(), e.end());
  }
  return b;
}

Expected<std::vector<float>> read_weights(const std::string& dir, uint32_t frames, uint32_t k) {
  const std::string path = dir + "/weights.f32";
  std::ifstream in(path, std::ios::binary);
  std::vector<float> w(std::size_t{frames} * k);
  in.read(reinterpret_cast<char*>(w.data()), static_cast<std::streamsize>(w.size() * 4));
  if (!in)
    return Error(Errc::kCorrupt, path + ": fewer than " + std::to_string(frames) + " frames of " +
                                     std::to_string(k) + " weights");
  return w;
}

// The model's mesh, its recomposition from the solved weights, and the distance between them
// on the recomposed mesh (0 dark blue .. 0.5 mm dark red), side by side.
// Returns the largest distance (mm).
Expected<float> write_picture(const std::string& path, std::span<const uint32_t> triangles,
                              std::span<const float> mesh, std::span<const float> back) {
  auto camera = render::frame_camera(mesh, render::CameraPreset::kThreeQuarter, 1.0f);
  if (!camera) return camera.error();
  render::RenderOptions ro;
  ro.width = ro.height = 360;
  render::Renderer renderer(ro);
  std::vector<float> distance(mesh.size() / 3);
  for (std::size_t v = 0; v < distance.size(); ++v)
    distance[v] = static_cast<float>(std::hypot(mesh[3 * v] - back[3 * v],
                                                mesh[3 * v + 1] - back[3 * v + 1],
                                                mesh[3 * v + 2] - back[3 * v + 2]));
  render::Image a, b, c;
  MT_RETURN_IF_ERROR(renderer.render({mesh, triangles}, *camera, &a));
  MT_RETURN_IF_ERROR(renderer.render({back, triangles}, *camera, &b));
  MT_RETURN_IF_ERROR(
      renderer.render({back, triangles}, *camera, &c, render::heatmap_colours(distance, 0, 0.5f)));
  MT_RETURN_IF_ERROR(
      render::write_png(path, render::side_by_side(render::side_by_side(a, b), c)));
  return *std::max_element(distance.begin(), distance.end());
}

Expected<json> run(const Options& o) {
  auto split = EvalSplit::open(o.data, o.facekit);
  if (!split) return split.error();
  auto basis = basis_of(o, split->face());
  if (!basis) return basis.error();
  if (basis->vertex_count != split->vertex_count())
    return Error(Errc::kInvalidArgument,
                 "the expression shapes have " + std::to_string(basis->vertex_count) +
                     " vertices, the dataset's faces " + std::to_string(split->vertex_count()));
  std::shared_ptr<const inference::Model> model;
  if (!o.model.empty()) {
    auto m = load_model(o.model, "", o.facekit);
    if (!m) return m.error();
    model = m->model;
  }
  inference::BlendshapeSolverOptions so;
  so.max_vertices = o.max_vertices;
  so.max_sweeps = o.max_sweeps;
  so.smoothing = static_cast<float>(o.smoothing);
  const uint32_t k = basis->count();
  const auto lips = split->lip_vertices();
  double weight_error = 0;
  int64_t weight_frames = 0;
  Distance truth_distance, model_distance;
  // --picture: the first sequence's model frame whose lips are farthest from the template.
  std::vector<float> picture_mesh, picture_back;
  double picture_opening = -1;
  std::vector<double> frame_us;
  int64_t sweeps = 0;
  uint32_t solve_vertices = 0;
  const size_t n =
      o.max_sequences ? std::min<size_t>(split->size(), o.max_sequences) : split->size();
  Progress progress("blendshapes", n, !o.json);
  for (size_t i = 0; i < n; ++i) {
    if (stop_requested()) return Error(Errc::kEndOfStream, "interrupted");
    auto item = split->load(i);
    if (!item) return item.error();
    auto truth_w = read_weights(split->sequence_dir(i), item->frames, k);
    if (!truth_w) return truth_w.error();
    auto solver = BlendshapeSolver::create(*basis, item->templ, so);
    if (!solver) return solver.error();
    solve_vertices = static_cast<uint32_t>(solver->solve_vertices().size());
    const std::size_t vs = item->templ.size();
    std::vector<float> w(k), back(vs);
    for (uint32_t f = 0; f < item->frames; ++f) {
      const std::span<const float> mesh(&item->truth[f * vs], vs);
      const auto t0 = std::chrono::steady_clock::now();
      Status s = solver->solve(mesh, w);
      const auto t1 = std::chrono::steady_clock::now();
      if (!s.ok()) {
        Error e = s.error();
        return e.context(split->sequence_dir(i));
      }
      frame_us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
      sweeps += solver->last_sweeps();
      for (uint32_t j = 0; j < k; ++j)
        weight_error +=
            std::abs(w[j] - (*truth_w)[std::size_t{f} * k + j]) / static_cast<double>(k);
      ++weight_frames;
      (void)solver->recompose(w, back);
      truth_distance.add(back, mesh, lips);
    }
    if (model) {
      solver->reset();
      Status st = animate_streaming(
          model, item->templ, item->audio, {1, false}, [&](const inference::AnimatedFrame& fr) {
            if (!solver->solve(fr.positions, w).ok() || !solver->recompose(w, back).ok()) return;
            model_distance.add(back, fr.positions, lips);
            if (i != 0 || o.picture.empty()) return;
            double opening = 0;
            for (uint32_t v : lips)
              opening += std::abs(fr.positions[3 * v + 1] - item->templ[3 * v + 1]);
            if (opening > picture_opening) {
              picture_opening = opening;
              picture_mesh.assign(fr.positions.begin(), fr.positions.end());
              picture_back = back;
            }
          });
      if (!st.ok()) {
        Error e = st.error();
        return e.context(split->sequence_dir(i));
      }
    }
    progress.update(i + 1, split->sequence_dir(i));
  }
  std::sort(frame_us.begin(), frame_us.end());
  auto q = [&](double p) {
    return frame_us.empty()
               ? 0.0
               : frame_us[static_cast<size_t>(p * static_cast<double>(frame_us.size() - 1))];
  };
  double mean_us = 0;
  for (double x : frame_us) mean_us += x / static_cast<double>(frame_us.size());
  json out = {
      {"ok", true},
      {"data", o.data},
      {"sequences", n},
      {"shapes", k},
      {"solve_vertices", solve_vertices},
      {"smoothing", o.smoothing},
      {"weight_error", weight_frames ? weight_error / static_cast<double>(weight_frames) : 0},
      {"truth", truth_distance.to_json()},
      {"frame_us_mean", mean_us},
      {"frame_us_p50", q(0.5)},
      {"frame_us_p99", q(0.99)},
      {"sweeps_mean", frame_us.empty()
                          ? 0.0
                          : static_cast<double>(sweeps) / static_cast<double>(frame_us.size())}};
  if (model) out["model"] = model_distance.to_json(), out["model_file"] = o.model;
  if (!o.picture.empty()) {
    if (picture_mesh.empty())
      return Error(Errc::kInvalidArgument, "--picture needs --model and a sequence");
    auto largest =
        write_picture(o.picture, split->face().triangles(), picture_mesh, picture_back);
    if (!largest) return largest.error();
    out["picture"] = o.picture;
    out["picture_largest_distance_mm"] = *largest;
  }
  return out;
}

}  // namespace

int cmd_blendshapes(std::span<const std::string> argv) {
  Options o;
  std::string smoothing;
  Args args(
      "meshtalk-lab blendshapes --data DATASET/SPLIT [--model M] [--expressions FILE]\n"
      "                         [--max-sequences N] [--max-vertices N] [--max-sweeps N]\n"
      "                         [--smoothing S] [--picture FILE.png] [--json]",
      "Solves every true mesh of a dataset split for its blendshape weights (the solver\n"
      "meshtalkd runs, mt/inference/blendshapes.h) and compares them with the weights that made\n"
      "the mesh: the mean absolute weight error, the recomposed mesh's mean vertex and lip\n"
      "error, and the solve's time per frame on this thread (µs). With --model, also the\n"
      "model's own meshes (streamed from each sequence's audio) against their recomposition.\n"
      "The expression shapes are the dataset's face model's, or FILE (expressions.bin).\n"
      "--picture draws the first sequence's most open model frame: the mesh, its\n"
      "recomposition from the solved weights, and their distance (0 blue .. 0.5 mm red).");
  args.option("--data", &o.data, "DIR", "a dataset split, e.g. DATASET/test", Args::kRequired)
      .option("--model", &o.model, "M", "a model (.pt or .mtd) whose meshes to solve too")
      .option("--expressions", &o.expressions, "FILE", "expression shapes (expressions.bin)")
      .option("--max-sequences", &o.max_sequences, "N", "only the first N sequences")
      .option("--max-vertices", &o.max_vertices, "N",
              "vertices the solve uses (default " +
                  std::to_string(inference::BlendshapeSolverOptions{}.max_vertices) +
                  "; 0: every moving vertex)")
      .option("--max-sweeps", &o.max_sweeps, "N",
              "Gauss-Seidel sweeps per frame at most (default " +
                  std::to_string(inference::BlendshapeSolverOptions{}.max_sweeps) + ")")
      .option("--smoothing", &smoothing, "S", "temporal smoothing in [0, 1) (default 0)")
      .option("--facekit", &o.facekit, "DIR", "the face model folder")
      .option("--picture", &o.picture, "FILE.png",
              "with --model: draw a frame as mesh, recomposition and their distance")
      .flag("--json", &o.json, "print the results as JSON on stdout");
  if (auto code = args.parse(argv)) return *code;
  if (!smoothing.empty()) {
    char* end = nullptr;
    o.smoothing = std::strtod(smoothing.c_str(), &end);
    if (end == smoothing.c_str() || *end != '\0' || !(o.smoothing >= 0 && o.smoothing < 1)) {
      std::cerr << "meshtalk-lab blendshapes: --smoothing " << smoothing
                << ": not a number in [0, 1)\n";
      return kExitUsage;
    }
  }
  install_stop_signals();
  auto r = run(o);
  if (!r) return fail_command("blendshapes", r.error(), o.json);
  if (o.json) {
    std::cout << r->dump() << std::endl;
  } else {
    const json& t = (*r)["truth"];
    std::printf(
        "%zu sequences, %lld frames, %u shapes on %u vertices: weight error %.4f, recomposed "
        "%.4f mm mean vertex / %.4f mm lip error; %.1f µs per frame (p50 %.1f, p99 %.1f), %.1f "
        "sweeps\n",
        (*r)["sequences"].get<size_t>(), t["frames"].get<long long>(),
        (*r)["shapes"].get<unsigned>(), (*r)["solve_vertices"].get<unsigned>(),
        (*r)["weight_error"].get<double>(), t["vertex_error_mm"].get<double>(),
        t["lip_error_mm"].get<double>(), (*r)["frame_us_mean"].get<double>(),
        (*r)["frame_us_p50"].get<double>(), (*r)["frame_us_p99"].get<double>(),
        (*r)["sweeps_mean"].get<double>());
    if (r->contains("model")) {
      const json& m = (*r)["model"];
      std::printf(
          "the model's meshes against their recomposition: %.4f mm mean vertex / %.4f mm "
          "lip error over %lld frames\n",
          m["vertex_error_mm"].get<double>(), m["lip_error_mm"].get<double>(),
          m["frames"].get<long long>());
    }
  }
  return 0;
}

}  // namespace mt::cli
