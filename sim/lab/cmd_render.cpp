// meshtalk-lab render: draw a sequence of face meshes into an MP4 (with its sound) or one frame
// into a PNG, with the software renderer of mt::render.
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "args.h"
#include "frame_stream.h"  // install_stop_signals, stop_requested
#include "lab_commands.h"
#include "mt/core/json.h"
#include "mt/facekit/face_model.h"
#include "mt/render/camera.h"
#include "mt/render/mesh_source.h"
#include "mt/render/png.h"
#include "mt/render/renderer.h"
#include "mt/render/video_writer.h"
#include "mt/talker/dataset.h"
#include "progress.h"

namespace mt::cli {
namespace {

using render::CameraPreset;

render::Vec3 axis(const std::string& name) {
  const float sign = name[0] == '-' ? -1.0f : 1.0f;
  const char a = name.back();
  return {a == 'x' ? sign : 0.0f, a == 'y' ? sign : 0.0f, a == 'z' ? sign : 0.0f};
}

// A dataset sequence (docs/dataset-format.md): meshes composed from the face model with the
// sequence's identity and blendshape weights, with its audio.wav, at 30 fps.
class SequenceSource final : public render::FrameSource {
 public:
  static Expected<std::unique_ptr<render::FrameSource>> open(const std::string& dir,
                                                              const std::string& facekit_dir) {
    auto seq = talker::read_sequence(dir);
    if (!seq.ok()) return seq.error();
    auto where = facekit::find_facekit_dir(facekit_dir);
    if (!where.ok()) return where.error();
    auto model = facekit::FaceModel::load(*where, seq->topology);
    if (!model.ok()) return model.error();
    if (model->expression_count() != seq->channels) {
      return Error(Errc::kCorrupt, dir + ": " + std::to_string(seq->channels) +
                                       " weights per frame, the face model has " +
                                       std::to_string(model->expression_count()) + " shapes");
    }
    std::unique_ptr<SequenceSource> s(new SequenceSource(std::move(*seq), std::move(*model)));
    s->face_.resize(std::size_t{s->model_.vertex_count()} * 3);
    MT_RETURN_IF_ERROR(s->model_.identity_face(s->seq_.identity, s->face_));
    return std::unique_ptr<render::FrameSource>(std::move(s));
  }
  std::size_t frame_count() const override { return seq_.frames; }
  Status read(std::size_t index, render::MeshData* frame) override {
    if (index >= seq_.frames) {
      return Error(Errc::kInvalidArgument, describe() + ": no frame " + std::to_string(index));
    }
    frame->positions.resize(face_.size());
    frame->triangles.assign(model_.triangles().begin(), model_.triangles().end());
    return model_.apply_expression(
        face_, std::span(seq_.weights).subspan(index * seq_.channels, seq_.channels),
        frame->positions);
  }
  double frame_rate() const override { return 30.0; }
  std::string audio_path() const override { return seq_.audio_path; }
  std::string describe() const override { return "dataset sequence " + seq_.dir; }

 private:
  SequenceSource(talker::SequenceData seq, facekit::FaceModel model)
      : seq_(std::move(seq)), model_(std::move(model)) {}
  talker::SequenceData seq_;
  facekit::FaceModel model_;
  std::vector<float> face_;  // the identity's neutral face, composed once
};

Expected<std::unique_ptr<render::FrameSource>> open_source(const std::string& meshes,
                                                            const std::string& sequence,
                                                            const std::string& facekit_dir) {
  if (!sequence.empty()) return SequenceSource::open(sequence, facekit_dir);
  auto dir = render::MeshDirectorySource::open(meshes);
  if (!dir) return dir.error();
  return std::unique_ptr<render::FrameSource>(std::move(*dir));
}

}  // namespace

int cmd_render(std::span<const std::string> argv) {
  std::string meshes, sequence, facekit_dir, out, png, audio, camera = "front", up = "y",
                                                                  forward = "z";
  int fps = 0, size = 640, supersample = 2;
  uint64_t frame_index = 0;
  bool json = false, quiet = false;
  Args args(
      "meshtalk-lab render (--meshes DIR | --sequence DATASET_SEQ_DIR) (--out VIDEO.mp4 [--audio "
      "A.wav] [--fps N] | --png FILE "
      "[--frame N]) [--camera front|three-quarter|both] [--size N] [--json]",
      "Draw the meshes in DIR (*.ply, *.obj, in file-name order: frame_000000.ply, ...) with the\n"
      "software renderer: into an H.264 video, muxed with the WAV given (cut to the shorter of\n"
      "the two), or one frame into a PNG. The camera is framed on the first frame drawn and\n"
      "stays put. 'both' puts the front and three-quarter views side by side.");
  args.option("--meshes", &meshes, "DIR", "folder of mesh files, one per frame")
      .option("--sequence", &sequence, "DIR", "a dataset sequence (DATASET/train/seq_000000): "
              "meshes from the face model, with its audio")
      .option("--facekit", &facekit_dir, "DIR", "with --sequence: the face model folder")
      .option("--out", &out, "VIDEO", "video to write (.mp4, .mkv, .mov)")
      .option("--png", &png, "FILE", "write one frame as a PNG instead of a video")
      .option("--frame", &frame_index, "N", "with --png: the frame to draw (default 0)")
      .option("--audio", &audio, "WAV", "sound to mux into the video (AAC)")
      .option("--fps", &fps, "N", "video frame rate (default 30)")
      .choice("--camera", &camera, {"front", "three-quarter", "both"}, "view (default front)")
      .option("--size", &size, "N", "each view is N x N pixels (default 640; even for video)")
      .option("--supersample", &supersample, "N", "N x N samples per pixel, 1..4 (default 2)")
      .choice("--up", &up, {"x", "y", "z", "-x", "-y", "-z"}, "the data's up axis (default y)")
      .choice("--forward", &forward, {"x", "y", "z", "-x", "-y", "-z"},
              "the way the face looks (default z)")
      .flag("--quiet", &quiet, "no progress bar on stderr")
      .flag("--json", &json, "print one JSON summary line on stdout at the end");
  if (auto code = args.parse(argv)) return *code;
  const auto usage = [](const std::string& message) {
    std::cerr << "meshtalk-lab render: " << message << "\n";
    return kExitUsage;
  };
  if (meshes.empty() == sequence.empty())
    return usage("give exactly one of --meshes DIR and --sequence DIR");
  if (out.empty() == png.empty()) return usage("give exactly one of --out VIDEO and --png FILE");
  if (!png.empty() && (!audio.empty() || fps != 0))
    return usage("--audio and --fps are for videos (--out)");
  if (size < 2 || size > 4096)
    return usage("--size " + std::to_string(size) + " out of range 2..4096");
  if (supersample < 1 || supersample > 4)
    return usage("--supersample " + std::to_string(supersample) + " out of range 1..4");
  if (axis(up).x * axis(forward).x + axis(up).y * axis(forward).y + axis(up).z * axis(forward).z !=
      0)
    return usage("--up " + up + " and --forward " + forward + " must be different axes");
  const auto fail = [](const std::string& message) {
    std::cerr << "meshtalk-lab render: " << message << "\n";
    return 1;
  };

  auto source = open_source(meshes, sequence, facekit_dir);
  if (!source) return fail(source.error().message());
  render::FrameSource& frames = **source;
  if (fps == 0) fps = frames.frame_rate() > 0 ? static_cast<int>(frames.frame_rate() + 0.5) : 30;
  if (audio.empty()) audio = frames.audio_path();
  const std::size_t first = png.empty() ? 0 : frame_index;
  if (first >= frames.frame_count())
    return fail("--frame " + std::to_string(first) + ": " + frames.describe() + " has " +
                std::to_string(frames.frame_count()) + " frames");
  const std::size_t last = png.empty() ? frames.frame_count() : first + 1;

  render::MeshData mesh;
  if (Status st = frames.read(first, &mesh); !st.ok()) return fail(st.error().message());
  std::vector<CameraPreset> presets;
  if (camera != "three-quarter") presets.push_back(CameraPreset::kFront);
  if (camera != "front") presets.push_back(CameraPreset::kThreeQuarter);
  render::FramingOptions framing;
  framing.axes = {axis(up), axis(forward)};
  std::vector<render::Camera> cameras;
  for (const CameraPreset preset : presets) {
    auto c = render::frame_camera(mesh.positions, preset, 1.0f, framing);
    if (!c) return fail(c.error().message());
    cameras.push_back(*c);
  }
  render::RenderOptions options;
  options.width = options.height = size;
  options.supersample = supersample;
  render::Renderer renderer(options);

  std::unique_ptr<render::VideoWriter> video;
  if (!out.empty()) {
    render::VideoOptions vo;
    vo.fps = fps;
    vo.audio_path = audio;
    auto v = render::VideoWriter::open(out, size * static_cast<int>(cameras.size()), size, vo);
    if (!v) return fail(v.error().message());
    video = std::move(*v);
  }

  install_stop_signals();
  Progress progress("rendering", last - first, !quiet && png.empty());
  const auto start = std::chrono::steady_clock::now();
  double render_s = 0;
  std::vector<render::Image> views(cameras.size());
  render::Image frame;
  for (std::size_t i = first; i < last; ++i) {
    if (stop_requested()) {
      progress.abort();
      return fail("interrupted; no video written");  // the writer removes its temporary file
    }
    if (i != first) {
      if (Status st = frames.read(i, &mesh); !st.ok()) {
        progress.abort();
        return fail(st.error().message());
      }
    }
    const auto t0 = std::chrono::steady_clock::now();
    for (std::size_t k = 0; k < cameras.size(); ++k) {
      if (Status st = renderer.render(mesh.view(), cameras[k], &views[k]); !st.ok()) {
        progress.abort();
        return fail(frames.describe() + ", frame " + std::to_string(i) + ": " +
                    st.error().message());
      }
    }
    frame = views.size() == 2 ? render::side_by_side(views[0], views[1]) : views[0];
    render_s += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    Status st = video ? video->write_frame(frame) : render::write_png(png, frame);
    if (!st.ok()) {
      progress.abort();
      return fail(st.error().message());
    }
    progress.update(i + 1 - first);
  }
  if (video) {
    if (Status st = video->finish(); !st.ok()) return fail(st.error().message());
  }
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const std::size_t count = last - first;
  const std::string path = video ? out : png;
  if (json) {
    JsonObject summary;
    summary.add("out", path)
        .add("frames", static_cast<uint64_t>(count))
        .add("seconds", video ? static_cast<double>(count) / fps : 0.0)
        .add("fps", fps)
        .add("width", frame.width)
        .add("height", frame.height)
        .add("camera", camera)
        .add("encoder", video ? video->encoder() : std::string("png"));
    if (video && !audio.empty())
      summary.add("audio", audio);
    else
      summary.add_null("audio");
    summary.add("elapsed_s", elapsed)
        .add("render_ms_per_frame", 1000.0 * render_s / static_cast<double>(count));
    std::cout << summary.str() << std::endl;
  } else if (video) {
    // stderr: the status of a command, which animate --json calls with stdout kept for JSON.
    std::cerr << "wrote " << count << " frames (" << static_cast<double>(count) / fps << " s, "
              << video->encoder() << (audio.empty() ? "" : ", with audio") << ") to " << out
              << "\n";
  } else {
    std::cerr << "wrote frame " << first << " to " << png << "\n";
  }
  return 0;
}

}  // namespace mt::cli
