// What the model commands (animate, retarget, dub, eval, quantcheck, bench) share: a model
// with a checked template, audio files at 16 kHz mono, mesh folders, and dataset splits with
// their ground-truth meshes composed from the face model.
#pragma once

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/facekit/face_model.h"
#include "mt/inference/animator.h"
#include "mt/inference/model.h"
#include "mt/mesh/mesh_io.h"

namespace mt::cli {

// The template: mesh_path (OBJ/PLY) when given, else the face model's neutral face.
Expected<mesh::Mesh> load_template(const std::string& mesh_path, const std::string& facekit_dir);

struct LoadedModel {
  std::shared_ptr<const inference::Model> model;
  mesh::Mesh templ;           // checked against the model's topology
  std::string template_name;  // the file, or "the face model's neutral face (DIR)"
};

// Loads the model (int8: engine chosen, see inference/model.h) and the template, and checks
// that they fit. `threads`: libtorch intra-op threads.
Expected<LoadedModel> load_model(const std::string& model_path, const std::string& template_path,
                                 const std::string& facekit_dir, int threads = 1);

// Any WAV/FLAC/... that libsndfile reads, any rate and channel count → 16 kHz mono; a file
// named *.raw is headerless 16 kHz mono s16le (the pocketsphinx convention). kInvalidArgument
// naming the file when it holds no sample.
Expected<std::vector<float>> read_audio_16k(const std::string& path);

// `audio` (16 kHz mono) through a new streaming Animator of `model` on the face `templ` (V×3),
// pushed in 10 ms blocks as the device's microphone delivers them, then finished: `on_frame`
// gets every frame in order (animate, eval-real). `compute_s` (optional) receives the seconds
// spent in the Animator. Errors: the Animator's; kEndOfStream "interrupted after N frames"
// when a stop signal (install_stop_signals) arrives.
Status animate_streaming(const std::shared_ptr<const inference::Model>& model,
                         std::span<const float> templ, std::span<const float> audio,
                         const inference::AnimatorOptions& options,
                         const inference::FrameCallback& on_frame, double* compute_s = nullptr);

// Writes T meshes (T×V×3) as DIR/frame_000000.<format>, ... with `triangles`, creating DIR.
// `label` names the progress bar ("" for none).
Status write_mesh_folder(const std::string& dir, std::span<const float> meshes,
                         std::span<const uint32_t> triangles, const std::string& format,
                         const std::string& label);

// Reads every mesh of a folder (file-name order; render::MeshDirectorySource's rule) as
// T×V×3, checking each has `vertex_count` vertices.
Expected<std::vector<float>> read_mesh_folder(const std::string& dir, uint32_t vertex_count);

// A dataset split (docs/dataset-format.md) for evaluation: DATASET/SPLIT, or DATASET with
// `split` given.
class EvalSplit {
 public:
  static Expected<EvalSplit> open(const std::string& path, const std::string& facekit_dir);

  size_t size() const { return sequences_.size(); }
  const std::string& root() const { return root_; }
  const std::string& split() const { return split_; }
  const std::string& sequence_dir(size_t i) const { return sequences_[i]; }
  const facekit::FaceModel& face() const { return *face_; }
  int fps() const { return fps_; }  // dataset.json's frame rate of the weights
  uint32_t vertex_count() const { return face_->vertex_count(); }
  // masks.json of the dataset.
  const std::vector<float>& upper_face() const { return upper_face_; }
  const std::vector<uint32_t>& lip_vertices() const { return lips_; }
  std::array<uint32_t, 68> landmarks() const;

  struct Item {
    std::vector<float> audio;     // 16 kHz mono
    std::vector<float> templ;     // the person's neutral face, V×3
    std::vector<float> truth;     // T×V×3
    uint32_t frames = 0;
    std::string voice;            // the speaker's voice name (meta.json), "" if none
    std::string engine;           // its speech engine (meta.json; "espeak-ng" if none)
    std::string text;             // what is said (meta.json)
  };
  Expected<Item> load(size_t i) const;

 private:
  std::string root_, split_;
  std::vector<std::string> sequences_;
  std::shared_ptr<facekit::FaceModel> face_;
  std::vector<float> upper_face_;
  std::vector<uint32_t> lips_;
  int fps_ = 30;
};

}  // namespace mt::cli
