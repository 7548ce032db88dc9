// mt::runtime: a MeshTalk model file loaded. Two kinds of file:
//   - a device model file (`.mtd`, docs/runtime.md "Device model files"): meta.json and the int8
//     weights of the native steps, run without libtorch. What meshtalkd reads; made from an
//     int8 TorchScript file by `meshtalk-lab model device`.
//   - a TorchScript file (training/export.py writes it; DESIGN.md "Model file",
//     training/README.md "Exported model file"), float or int8, with the whole-sequence methods
//     the lab needs: only in binaries that link mt::torchscript and call enable_torchscript()
//     (mt/inference/torchscript.h). Elsewhere loading one is kNotSupported, saying so.
//
// No libtorch here or in mt::runtime: only inference/src/torch_*.cpp (mt::torchscript) include
// it. Every libtorch exception is caught there and returned as an Error naming the file and the
// method.
//
// Threads: a loaded Model is immutable. Its methods may be called from several threads at
// once (TorchScript methods are re-entrant); each Animator keeps its own state. libtorch's
// intra-op thread count is process-wide: load() sets it from LoadOptions::threads.
#pragma once

#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/inference/mel.h"

namespace mt::inference {

class AudioStep;
class ContextStep;
class DecoderStep;
class ModelBackend;

inline constexpr int kModelFormatVersion = 1;

enum class ModelKind { kMeshTalk, kRegressionBaseline };

// What meta.json says, validated by load().
struct ModelMeta {
  int format_version = 0;
  ModelKind kind = ModelKind::kMeshTalk;
  int sample_rate = 16000;
  int fps = 30;
  MelSettings mel;
  int lookahead_ms = 0;
  int context_ms = 0;
  int lookahead_frames = 0;     // mel frames after j(t) that frame t's code needs
  int code_size = 0;            // audio code A
  int window_frames = 0;        // mel frames of one audio window (context + 1 + look-ahead)
  int visual_to_mel_num = 10;   // j(t) = floor((num·t + half) / den)
  int visual_to_mel_half = 1;
  int visual_to_mel_den = 3;
  int heads = 0;                // H (0 for the baseline)
  int classes = 0;              // C (0 for the baseline)
  uint32_t vertex_count = 0;
  uint32_t triangle_count = 0;
  std::string triangles_sha256;  // topology fingerprint, see topology_sha256()
  std::vector<float> mouth, eyelids, upper_face;  // per-vertex weights in [0, 1]
  std::vector<uint32_t> lip_vertices;
  bool quantized = false;
  std::string engine;           // quantized engine the file was packed for ("" if float)
  std::string config_name;      // "tiny", "default", ...
  std::string json;             // meta.json as stored

  // Mel frame of visual frame t (the frame's centre).
  int64_t mel_of_frame(int64_t t) const {
    return (visual_to_mel_num * t + visual_to_mel_half) / visual_to_mel_den;
  }
  // Visual frames whose mel frames j(t) + lookahead lie in [0, mel_frames).
  int64_t frames_for_mel(int64_t mel_frames) const;
  // Visual frames of n_samples of audio: floor(n · fps / sample_rate).
  int64_t frames_for_samples(int64_t n_samples) const {
    return n_samples * fps / sample_rate;
  }
};

// Parses and validates meta.json text; errors name `origin` (the model file) and the key.
Expected<ModelMeta> parse_model_meta(const std::string& json, const std::string& origin);

// Hex SHA-256 of the triangles as uint32 little-endian, row-major (training/README.md
// "Topology fingerprint").
std::string topology_sha256(std::span<const uint32_t> triangles);

// TorchScript files' options; a device model file runs on one thread with the native kernels
// and refuses an engine (kInvalidArgument).
struct LoadOptions {
  int threads = 1;            // libtorch intra-op threads (process-wide); 0: leave as is
  std::string engine;         // "" chooses (torchscript.h choose_engine); else this one or
                              // kNotSupported
  // A quantized model on a libtorch without any quantized engine: load `float_fallback`
  // instead (a float export of the same model) when set, else fail.
  std::string float_fallback;
  // Run the context model's step natively in C++ (docs/runtime.md, "The native context
  // step") when the file has the pack_step() weights: float files the head loop (TorchScript
  // the codes-independent part), int8 files all of it on int8 weights. Used by every
  // stream (new_context_step()). Off: TorchScript's context_step (the reference).
  bool native_context = true;
  // Run the decoder's step natively on the int8 file's own weights (docs/runtime.md, "Native
  // steps"): int8 MeshTalk files (new_decoder_step()). Off: TorchScript's decode_step (the
  // reference).
  bool native_decoder = true;
  // Run the audio encoder's streaming step natively on the file's own weights, files whose
  // audio encoder is int8 (new_audio_step()). Off: TorchScript's audio_push.
  bool native_audio = true;
};

class Model {
 public:
  // Loads a device model file, or a TorchScript file where enabled. Errors name the file:
  // kNotFound (missing), kCorrupt (not a TorchScript archive, no meta.json, a method missing;
  // a device file's checksum or arrays), kBadFormat (neither kind of model file, a device file
  // of another version, meta.json unreadable or of another format_version, inconsistent
  // sizes), kNotSupported (a TorchScript file where TorchScript is not enabled; a quantized
  // model and no quantized engine, or the requested engine absent), kInvalidArgument (an
  // engine asked of a device file).
  static Expected<std::shared_ptr<const Model>> load(const std::string& path,
                                                     const LoadOptions& options = {});
  ~Model();
  Model(const Model&) = delete;
  Model& operator=(const Model&) = delete;

  const std::string& path() const { return path_; }
  const ModelMeta& meta() const { return meta_; }
  // Quantized engine set for this model ("" for a float model, "native" for a device file).
  const std::string& engine() const { return engine_; }
  // True when `float_fallback` was loaded in place of the quantized file.
  bool fell_back() const { return fell_back_; }
  // Which steps run natively (LoadOptions::native_*, and what the file allows).
  bool native_context() const;
  bool native_decoder() const;
  bool native_audio() const;

  // A template (neutral face, V×3 mm) with its triangles: kInvalidArgument naming `origin`
  // when its vertex count or triangle fingerprint differ from the model's topology.
  Status check_template(std::span<const float> positions, std::span<const uint32_t> triangles,
                        const std::string& origin) const;

  // ---- whole-sequence path (offline commands, evaluation, parity checks) ----------------
  // sample() and decode() run on every file; the others need TorchScript's sequence methods
  // and answer kNotSupported for a device model file.
  // The utterance's 16 kHz mono samples → frames×A audio codes of its first `frames` visual
  // frames. The log-mel is the model's own (meta().mel), so no caller computes it otherwise.
  Expected<std::vector<float>> audio_codes(std::span<const float> samples, int64_t frames) const;
  // Autoregressive sampling of T frames, frame by frame with new_context_step();
  // gumbel: T×H×C noise (zeros: argmax) → T×H codes.
  Expected<std::vector<int64_t>> sample(std::span<const float> audio_codes,
                                        std::span<const float> gumbel) const;
  // Teacher-forced context logits: T×H codes, T×A audio codes → T×H×C.
  Expected<std::vector<float>> context_logits(std::span<const int64_t> codes,
                                              std::span<const float> audio_codes) const;
  // Re-targeting / dubbing: T meshes (T×V×3) of the person with `template_positions`, and
  // their T×A audio codes → T×H codes.
  Expected<std::vector<int64_t>> encode(std::span<const float> meshes,
                                        std::span<const float> audio_codes,
                                        std::span<const float> template_positions) const;
  // T×H codes + template → T×V×3 meshes (mm), frame by frame with new_decoder_step().
  Expected<std::vector<float>> decode(std::span<const int64_t> codes,
                                      std::span<const float> template_positions) const;
  // One frame's audio code from its whole mel window (window_frames × n_mels), from scratch:
  // the benchmark's reference, which samples the way the original release does.
  // kNotSupported for model files exported before the method existed.
  Expected<std::vector<float>> audio_window_code(std::span<const float> window) const;
  // Regression baseline only: the utterance's samples + template → frames×V×3 meshes.
  Expected<std::vector<float>> baseline_animate(std::span<const float> samples,
                                                std::span<const float> template_positions,
                                                int64_t frames) const;

  // ---- per-frame steps (inference/src/steps.h) -------------------------------------------
  // One stream's steps, each TorchScript's method or the native code as load() chose
  // (LoadOptions::native_*): what the Animator, sample() and decode() run. Errors: kInternal
  // or kCorrupt naming the file and the method; new_context_step: kNotSupported for the
  // regression baseline.
  Expected<std::unique_ptr<AudioStep>> new_audio_step() const;
  Expected<std::unique_ptr<ContextStep>> new_context_step() const;
  Expected<std::unique_ptr<DecoderStep>> new_decoder_step() const;

 private:
  Model() = default;
  std::string path_;
  ModelMeta meta_;
  std::string engine_;
  bool fell_back_ = false;
  std::unique_ptr<ModelBackend> impl_;         // inference/src/backend.h
  std::shared_ptr<const MelSpectrogram> mel_;  // meta_.mel's, for the whole-sequence path
};

}  // namespace mt::inference
