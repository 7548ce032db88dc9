// meshtalk-lab animate / retarget / dub: offline use of a model on files (issue 5 §3).
//   animate   audio → a mesh per 1/30 s, through the streaming Animator the device runs
//   retarget  the paper's re-targeting (§4.3): encode a mesh sequence of one person with its
//             audio into codes, decode them on another person's face
//   dub       mesh dubbing: encode an existing mesh sequence with NEW audio (the expression
//             input keeps the upper face, the audio drives the lips), decode on the same face
#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include "args.h"
#include "frame_stream.h"
#include "lab_commands.h"
#include "model_io.h"
#include "mouth_plot.h"
#include "mt/core/json.h"
#include "mt/inference/animator.h"
#include "mt/inference/mel.h"
#include "mt/inference/metrics.h"
#include "mt/mesh/mesh_io.h"
#include "progress.h"

namespace mt::cli {
namespace {

using inference::Animator;
using inference::Model;

int fail(const char* cmd, const std::string& message) {
  std::cerr << "meshtalk " << cmd << ": " << message << "\n";
  return 1;
}

std::string frame_path(const std::string& dir, int64_t index, const std::string& format) {
  char name[64];
  std::snprintf(name, sizeof name, "frame_%06lld.%s", static_cast<long long>(index), format.c_str());
  return (std::filesystem::path(dir) / name).string();
}

Status make_folder(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir))
    return Error(Errc::kIo, "cannot create output folder " + dir + ": " +
                                (ec ? ec.message() : "not a folder"));
  return Status::Ok();
}

int render_video(const std::string& meshes, const std::string& video, const std::string& audio) {
  const std::vector<std::string> args = {"--meshes", meshes, "--out", video, "--audio", audio};
  return cmd_render(args);
}

}  // namespace

int cmd_animate(std::span<const std::string> argv) {
  std::string model_path, audio_path, template_path, out, video, facekit, mouth, format = "ply";
  uint64_t seed = 1;
  int threads = 1;
  bool argmax = false, json = false, quiet = false;
  Args args(
      "meshtalk-lab animate --model M --audio IN.wav [--template FACE.obj] --out DIR "
      "[--video OUT.mp4] [--mouth PLOT.svg] [--seed S] [--argmax] [--json]",
      "Animate a face from a sound file with the streaming runtime the device runs: one\n"
      "mesh per 1/30 s of audio as DIR/frame_000000.ply, ... (any WAV rate and channel\n"
      "count; resampled to 16 kHz mono), optionally rendered into a video with the sound.");
  args.option("--model", &model_path, "M", "exported model (.pt, float or int8)", Args::kRequired)
      .option("--audio", &audio_path, "WAV", "the speech to animate", Args::kRequired)
      .option("--template", &template_path, "MESH", "the face (OBJ/PLY of the model's topology; "
              "default: the face model's neutral face)")
      .option("--out", &out, "DIR", "output folder (created)", Args::kRequired)
      .option("--video", &video, "MP4", "also render the meshes into this video, with the sound")
      .option("--mouth", &mouth, "SVG",
              "also plot the mouth's opening (inner lips, landmarks 62-66) against the sound's "
              "loudness into this SVG, with the numbers in the .csv beside it")
      .option("--seed", &seed, "S", "sampling seed (default 1)")
      .flag("--argmax", &argmax, "most likely codes instead of sampling")
      .choice("--format", &format, {"ply", "obj"}, "mesh file format (default ply)")
      .option("--threads", &threads, "N", "libtorch threads (default 1)")
      .option("--facekit", &facekit, "DIR", "the face model folder")
      .flag("--quiet", &quiet, "no progress bar")
      .flag("--json", &json, "print one JSON summary line on stdout");
  if (auto code = args.parse(argv)) return *code;
  install_stop_signals();
  auto loaded = load_model(model_path, template_path, facekit, threads);
  if (!loaded) return fail("animate", loaded.error().message());
  auto audio = read_audio_16k(audio_path);
  if (!audio) return fail("animate", audio.error().message());
  if (Status st = make_folder(out); !st.ok()) return fail("animate", st.error().message());
  std::array<uint32_t, 68> landmarks{};
  if (!mouth.empty()) {
    auto dir = facekit::find_facekit_dir(facekit);
    if (!dir) return fail("animate", dir.error().message());
    auto face = facekit::FaceModel::load(*dir);
    if (!face) return fail("animate", face.error().message());
    if (face->vertex_count() != loaded->model->meta().vertex_count)
      return fail("animate", "--mouth: the face model in " + *dir + " has " +
                                 std::to_string(face->vertex_count()) +
                                 " vertices, the model animates " +
                                 std::to_string(loaded->model->meta().vertex_count));
    std::copy(face->landmarks().begin(), face->landmarks().end(), landmarks.begin());
  }
  std::vector<double> opening;

  const int64_t frames = loaded->model->meta().frames_for_samples(static_cast<int64_t>(audio->size()));
  Progress progress("animating", static_cast<size_t>(frames), !quiet && !json);
  Status write_status;
  int64_t written = 0;
  double compute_s = 0;
  const auto sink = [&](const inference::AnimatedFrame& f) {
    if (!write_status.ok()) return;
    write_status =
        mesh::write_mesh(frame_path(out, f.index, format), f.positions, loaded->templ.triangles);
    if (!mouth.empty()) opening.push_back(inference::mouth_opening(f.positions, landmarks));
    ++written;
    progress.update(static_cast<size_t>(written));
  };
  if (Status st = animate_streaming(loaded->model, loaded->templ.positions, *audio,
                                    {seed, argmax}, sink, &compute_s);
      !st.ok()) {
    progress.abort();
    return fail("animate", st.error().message());
  }
  if (!write_status.ok()) return fail("animate", write_status.error().message());
  const int rate = loaded->model->meta().sample_rate;
  const double seconds = static_cast<double>(audio->size()) / rate;
  if (!video.empty() && render_video(out, video, audio_path) != 0)
    return fail("animate", "the meshes are in " + out + ", but the video failed");
  inference::MouthFollowsSound follows;
  std::string mouth_csv;
  if (!mouth.empty()) {
    const int fps = loaded->model->meta().fps;
    const std::vector<double> loud =
        inference::loudness_db(*audio, rate, fps, static_cast<int64_t>(opening.size()));
    follows = inference::mouth_follows_sound(opening, loud);
    mouth_csv = (mouth.size() > 4 && mouth.ends_with(".svg") ? mouth.substr(0, mouth.size() - 4)
                                                             : mouth) +
                ".csv";
    const std::string title = audio_path + ": mouth opening (red) and loudness (grey), " +
                              (argmax ? std::string("argmax") : "seed " + std::to_string(seed));
    if (Status st = write_mouth_plot(mouth, title, opening, loud, fps); !st.ok())
      return fail("animate", st.error().message());
    if (Status st = write_mouth_csv(mouth_csv, opening, loud, fps); !st.ok())
      return fail("animate", st.error().message());
  }
  if (json) {
    JsonObject o;
    o.add("frames", written)
        .add("audio_s", seconds)
        .add("out", out)
        .add("video", video)
        .add("model", model_path)
        .add("quantized", loaded->model->meta().quantized)
        .add("seed", seed)
        .add("argmax", argmax)
        .add("rtf", seconds > 0 ? compute_s / seconds : 0.0);
    if (!mouth.empty()) {
      JsonObject m;
      m.add("plot", mouth)
          .add("csv", mouth_csv)
          .add("speech_frames", follows.speech_frames)
          .add("silence_frames", follows.silence_frames)
          .add("open_speech_mm", follows.open_speech_mm)
          .add("open_silence_mm", follows.open_silence_mm)
          .add("correlation", follows.correlation);
      o.add_raw("mouth", m.str());
    }
    std::cout << o.str() << "\n";
  } else {
    std::cerr << "meshtalk-lab animate: " << written << " frames (" << seconds << " s of audio) in "
              << out << (video.empty() ? "" : ", video " + video) << "\n";
    if (!mouth.empty())
      std::cerr << "meshtalk-lab animate: mouth opening " << follows.open_speech_mm << " mm over "
                << follows.speech_frames << " speech frames, " << follows.open_silence_mm
                << " mm over " << follows.silence_frames
                << " silent ones; correlation with loudness " << follows.correlation << "; plot "
                << mouth << ", numbers " << mouth_csv << "\n";
  }
  return 0;
}

namespace {

// Shared by retarget and dub: encode `meshes` of the person `source_template` with the codes of
// `audio`, decode on `target`, write.
int encode_decode(const char* cmd, const std::string& model_path, const std::string& meshes_dir,
                  const std::string& audio_path, const std::string& source_template,
                  const std::string& target_template, const std::string& out,
                  const std::string& format, const std::string& facekit, bool json) {
  auto target = load_model(model_path, target_template, facekit);
  if (!target) return fail(cmd, target.error().message());
  const Model& m = *target->model;
  if (m.meta().kind != inference::ModelKind::kMeshTalk)
    return fail(cmd, model_path + ": the regression baseline has no expression encoder");
  auto source = load_template(source_template, facekit);
  if (!source) return fail(cmd, source.error().message());
  if (Status st = m.check_template(source->positions, source->triangles,
                                   source_template.empty() ? "the face model's neutral face"
                                                           : source_template);
      !st.ok())
    return fail(cmd, st.error().message());
  auto meshes = read_mesh_folder(meshes_dir, m.meta().vertex_count);
  if (!meshes) return fail(cmd, meshes.error().message());
  auto audio = read_audio_16k(audio_path);
  if (!audio) return fail(cmd, audio.error().message());
  const int64_t stride = int64_t{m.meta().vertex_count} * 3;
  const int64_t mesh_frames = static_cast<int64_t>(meshes->size()) / stride;
  const int64_t audio_frames = m.meta().frames_for_samples(static_cast<int64_t>(audio->size()));
  const int64_t frames = std::min(mesh_frames, audio_frames);
  if (frames == 0) return fail(cmd, "no frame: " + audio_path + " is shorter than 1/30 s");
  if (mesh_frames != audio_frames)
    std::cerr << "meshtalk " << cmd << ": " << meshes_dir << " has " << mesh_frames
              << " frames, " << audio_path << " " << audio_frames << "; using the first "
              << frames << "\n";
  auto codes_a = m.audio_codes(*audio, frames);
  if (!codes_a) return fail(cmd, codes_a.error().message());
  auto codes = m.encode(std::span<const float>(*meshes).first(static_cast<size_t>(frames * stride)),
                        *codes_a, source->positions);
  if (!codes) return fail(cmd, codes.error().message());
  auto decoded = m.decode(*codes, target->templ.positions);
  if (!decoded) return fail(cmd, decoded.error().message());
  if (Status st = write_mesh_folder(out, *decoded, target->templ.triangles, format,
                                    json ? "" : std::string("writing"));
      !st.ok())
    return fail(cmd, st.error().message());
  if (json) {
    JsonObject o;
    o.add("frames", frames).add("out", out).add("model", model_path);
    std::cout << o.str() << "\n";
  } else {
    std::cerr << "meshtalk " << cmd << ": " << frames << " frames in " << out << "\n";
  }
  return 0;
}

}  // namespace

int cmd_retarget(std::span<const std::string> argv) {
  std::string model, meshes, audio, source, target, out, format = "ply", facekit;
  bool json = false;
  Args args(
      "meshtalk-lab retarget --model M --meshes DIR --audio A.wav --template TARGET.obj "
      "--out DIR [--source-template S.obj] [--json]",
      "Re-targeting (MeshTalk §4.3): the motion of a mesh sequence of one person (DIR,\n"
      "with its audio A.wav) carried over to another face: encoded into the categorical\n"
      "codes with the person's neutral face (--source-template; default the face model's\n"
      "neutral face) and decoded on TARGET.");
  args.option("--model", &model, "M", "exported MeshTalk model (.pt)", Args::kRequired)
      .option("--meshes", &meshes, "DIR", "the source sequence, one mesh per frame",
              Args::kRequired)
      .option("--audio", &audio, "WAV", "the source sequence's audio", Args::kRequired)
      .option("--template", &target, "MESH", "the target face (neutral, model topology)",
              Args::kRequired)
      .option("--source-template", &source, "MESH", "the source person's neutral face")
      .option("--out", &out, "DIR", "output folder (created)", Args::kRequired)
      .choice("--format", &format, {"ply", "obj"}, "mesh file format (default ply)")
      .option("--facekit", &facekit, "DIR", "the face model folder")
      .flag("--json", &json, "print one JSON summary line on stdout");
  if (auto code = args.parse(argv)) return *code;
  return encode_decode("retarget", model, meshes, audio, source, target, out, format, facekit, json);
}

int cmd_dub(std::span<const std::string> argv) {
  std::string model, meshes, audio, templ, out, format = "ply", facekit;
  bool json = false;
  Args args(
      "meshtalk-lab dub --model M --meshes DIR --audio NEW.wav --out DIR [--template FACE.obj] "
      "[--json]",
      "Mesh dubbing: an existing mesh sequence of a person re-animated for new speech.\n"
      "The expression encoder keeps what audio does not explain (eyes, brows, blinks) from\n"
      "the meshes, the audio encoder drives the mouth from NEW.wav (the cross-modality\n"
      "disentanglement of MeshTalk §3.1). FACE: the person's neutral face (default: the face\n"
      "model's neutral face).");
  args.option("--model", &model, "M", "exported MeshTalk model (.pt)", Args::kRequired)
      .option("--meshes", &meshes, "DIR", "the sequence to dub, one mesh per frame",
              Args::kRequired)
      .option("--audio", &audio, "WAV", "the new speech", Args::kRequired)
      .option("--template", &templ, "MESH", "the person's neutral face")
      .option("--out", &out, "DIR", "output folder (created)", Args::kRequired)
      .choice("--format", &format, {"ply", "obj"}, "mesh file format (default ply)")
      .option("--facekit", &facekit, "DIR", "the face model folder")
      .flag("--json", &json, "print one JSON summary line on stdout");
  if (auto code = args.parse(argv)) return *code;
  return encode_decode("dub", model, meshes, audio, templ, templ, out, format, facekit, json);
}

}  // namespace mt::cli
