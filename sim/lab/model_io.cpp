#include "model_io.h"

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "mt/facekit/region_masks.h"
#include "mt/render/mesh_source.h"
#include "mt/sim/wav_file.h"
#include "mt/talker/dataset.h"
#include "frame_stream.h"
#include "progress.h"

namespace mt::cli {

Expected<mesh::Mesh> load_template(const std::string& mesh_path, const std::string& facekit_dir) {
  if (!mesh_path.empty()) return mesh::read_mesh(mesh_path);
  auto dir = facekit::find_facekit_dir(facekit_dir);
  if (!dir.ok()) return dir.error();
  auto model = facekit::FaceModel::load(*dir);
  if (!model.ok()) return model.error();
  mesh::Mesh m;
  m.positions.assign(model->neutral().begin(), model->neutral().end());
  m.triangles.assign(model->triangles().begin(), model->triangles().end());
  return m;
}

Expected<LoadedModel> load_model(const std::string& model_path, const std::string& template_path,
                                 const std::string& facekit_dir, int threads) {
  inference::LoadOptions lo;
  lo.threads = threads;
  auto model = inference::Model::load(model_path, lo);
  if (!model) return model.error();
  auto templ = load_template(template_path, facekit_dir);
  if (!templ) return templ.error();
  LoadedModel out;
  out.template_name = template_path.empty() ? "the face model's neutral face" : template_path;
  MT_RETURN_IF_ERROR((*model)->check_template(templ->positions, templ->triangles,
                                              out.template_name));
  out.model = std::move(*model);
  out.templ = std::move(*templ);
  return out;
}

namespace {

// Headerless 16 kHz mono signed 16-bit little-endian.
Expected<std::vector<float>> read_raw_s16le(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return Error(Errc::kNotFound, path + ": cannot open");
  std::vector<float> out;
  unsigned char b[2];
  while (in.read(reinterpret_cast<char*>(b), 2))
    out.push_back(static_cast<float>(static_cast<int16_t>(b[0] | (b[1] << 8))) / 32768.0f);
  if (out.empty()) return Error(Errc::kInvalidArgument, path + ": no audio (0 samples)");
  return out;
}

}  // namespace

Expected<std::vector<float>> read_audio_16k(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  if (ext == ".raw") return read_raw_s16le(path);
  auto clip = sim::read_audio_file(path);
  if (!clip) return clip.error();
  if (clip->frames() == 0) return Error(Errc::kInvalidArgument, path + ": no audio (0 samples)");
  if (clip->sample_rate == 16000 && clip->channels == 1) return std::move(clip->samples);
  auto mono = sim::convert_clip(*clip, 16000, 1);
  if (!mono) return mono.error().context(path);
  return std::move(mono->samples);
}

Status animate_streaming(const std::shared_ptr<const inference::Model>& model,
                         std::span<const float> templ, std::span<const float> audio,
                         const inference::AnimatorOptions& options,
                         const inference::FrameCallback& on_frame, double* compute_s) {
  auto animator = inference::Animator::create(model, templ, options);
  if (!animator) return animator.error();
  int64_t frames = 0;
  const inference::FrameCallback count = [&](const inference::AnimatedFrame& f) {
    ++frames;
    on_frame(f);
  };
  double spent = 0;
  // 10 ms (a mel hop), as the microphone delivers it.
  const auto kBlock = static_cast<size_t>(model->meta().mel.hop);
  for (size_t i = 0; i < audio.size(); i += kBlock) {
    if (stop_requested())
      return Error(Errc::kEndOfStream, "interrupted after " + std::to_string(frames) + " frames");
    const auto t0 = std::chrono::steady_clock::now();
    Status st = (*animator)->push(audio.subspan(i, std::min(kBlock, audio.size() - i)), 0, count);
    spent += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    MT_RETURN_IF_ERROR(st);
  }
  MT_RETURN_IF_ERROR((*animator)->finish(count));
  if (compute_s) *compute_s = spent;
  return Status::Ok();
}

Status write_mesh_folder(const std::string& dir, std::span<const float> meshes,
                         std::span<const uint32_t> triangles, const std::string& format,
                         const std::string& label) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir))
    return Error(Errc::kIo, "cannot create output folder " + dir + ": " +
                                     (ec ? ec.message() : "not a folder"));
  uint32_t v = 0;
  for (uint32_t i : triangles) v = std::max(v, i + 1);
  const size_t stride = size_t{v} * 3;
  if (stride == 0 || meshes.size() % stride != 0)
    return Error(Errc::kInvalidArgument, "meshes do not match the triangles' vertex count");
  const size_t t = meshes.size() / stride;
  Progress progress(label, t, !label.empty());
  for (size_t f = 0; f < t; ++f) {
    char name[64];
    std::snprintf(name, sizeof name, "frame_%06zu.%s", f, format.c_str());
    const std::string path = (std::filesystem::path(dir) / name).string();
    if (Status st = mesh::write_mesh(path, meshes.subspan(f * stride, stride), triangles);
        !st.ok()) {
      progress.abort();
      return st;
    }
    progress.update(f + 1);
  }
  return Status::Ok();
}

Expected<std::vector<float>> read_mesh_folder(const std::string& dir, uint32_t vertex_count) {
  auto src = render::MeshDirectorySource::open(dir);
  if (!src) return src.error();
  std::vector<float> out;
  out.reserve((*src)->frame_count() * vertex_count * 3);
  render::MeshData mesh;
  for (size_t i = 0; i < (*src)->frame_count(); ++i) {
    MT_RETURN_IF_ERROR((*src)->read(i, &mesh));
    if (mesh.vertex_count() != vertex_count)
      return Error(Errc::kInvalidArgument,
                        (*src)->files()[i] + ": " + std::to_string(mesh.vertex_count()) +
                            " vertices, the model animates " + std::to_string(vertex_count));
    out.insert(out.end(), mesh.positions.begin(), mesh.positions.end());
  }
  return out;
}

// ---------------------------------------------------------------------------- EvalSplit

Expected<EvalSplit> EvalSplit::open(const std::string& path, const std::string& facekit_dir) {
  namespace fs = std::filesystem;
  EvalSplit s;
  fs::path p(path);
  if (fs::is_regular_file(p / "dataset.json"))
    return Error(Errc::kInvalidArgument,
                      path + ": a whole dataset; give one split, e.g. " + (p / "test").string());
  if (!fs::is_regular_file(p.parent_path() / "dataset.json"))
    return Error(Errc::kNotFound, (p.parent_path() / "dataset.json").string() +
                                           ": missing (" + path + " is not a dataset split)");
  s.root_ = p.parent_path().string();
  s.split_ = p.filename().string();
  const std::string info_path = (p.parent_path() / "dataset.json").string();
  nlohmann::json info;
  {
    std::ifstream in(info_path);
    std::stringstream ss;
    ss << in.rdbuf();
    try {
      info = nlohmann::json::parse(ss.str());
    } catch (const nlohmann::json::exception& e) {
      return Error(Errc::kCorrupt, info_path + ": not JSON: " + e.what());
    }
  }
  if (info.value("format_version", 0) != 1)
    return Error(Errc::kBadFormat, info_path + ": format_version is not 1");
  const auto splits = info.find("splits");
  if (splits == info.end() || !splits->contains(s.split_))
    return Error(Errc::kInvalidArgument, info_path + ": no split '" + s.split_ + "'");
  for (const auto& name : (*splits)[s.split_]) s.sequences_.push_back((p / name.get<std::string>()).string());
  if (s.sequences_.empty())
    return Error(Errc::kInvalidArgument, info_path + ": split '" + s.split_ + "' is empty");
  const std::string topology = info.value("topology", "narrow");
  s.fps_ = info.value("fps", 30);
  if (s.fps_ <= 0 || s.fps_ > 1000)
    return Error(Errc::kCorrupt, info_path + ": fps " + std::to_string(s.fps_) + " is not a frame rate");
  auto dir = facekit::find_facekit_dir(facekit_dir);
  if (!dir) return dir.error();
  auto face = facekit::FaceModel::load(
      *dir, topology == "full" ? facekit::Topology::kFull : facekit::Topology::kNarrow);
  if (!face) return face.error();
  s.face_ = std::make_shared<facekit::FaceModel>(std::move(*face));
  auto masks = facekit::read_masks_json((p.parent_path() / "masks.json").string());
  if (!masks) return masks.error();
  if (masks->upper_face.size() != s.face_->vertex_count())
    return Error(Errc::kCorrupt, (p.parent_path() / "masks.json").string() +
                                          ": masks for another vertex count");
  s.upper_face_ = std::move(masks->upper_face);
  s.lips_ = std::move(masks->lip_vertices);
  return s;
}

std::array<uint32_t, 68> EvalSplit::landmarks() const {
  std::array<uint32_t, 68> out{};
  for (size_t i = 0; i < 68; ++i) out[i] = face_->landmarks()[i];
  return out;
}

Expected<EvalSplit::Item> EvalSplit::load(size_t i) const {
  auto seq = talker::read_sequence(sequences_[i]);
  if (!seq) return seq.error();
  if (seq->channels != face_->expression_count())
    return Error(Errc::kCorrupt, sequences_[i] + ": " + std::to_string(seq->channels) +
                                          " weights per frame, the face model has " +
                                          std::to_string(face_->expression_count()));
  Item item;
  auto audio = read_audio_16k(seq->audio_path);
  if (!audio) return audio.error();
  item.audio = std::move(*audio);
  item.frames = seq->frames;
  item.voice = seq->voice;
  item.engine = seq->engine;
  item.text = seq->text;
  const size_t stride = size_t{face_->vertex_count()} * 3;
  item.templ.resize(stride);
  MT_RETURN_IF_ERROR(face_->identity_face(seq->identity, item.templ));
  item.truth.resize(stride * seq->frames);
  for (uint32_t f = 0; f < seq->frames; ++f)
    MT_RETURN_IF_ERROR(face_->apply_expression(
        item.templ, std::span(seq->weights).subspan(size_t{f} * seq->channels, seq->channels),
        std::span(item.truth).subspan(f * stride, stride)));
  return item;
}

}  // namespace mt::cli
