// Device model files (inference/src/native_file.cpp, native_weights.cpp: what meshtalkd reads as
// its model). A checksum guards the file, so random bytes would never get past it: the harness
// writes a small valid device model once (V=4, H=4, C=16, every step int8), and each input
// patches it, in 5-byte records (u32 offset into the file without its checksum, then the byte
// to put there; a record whose offset is 0xFFFFFFFF cuts the file there instead), before the
// checksum is recomputed. Either Model::load refuses the file with an error, or the loaded model
// runs a frame of each step on a template; never a crash, a hang or an unbounded allocation.
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "fuzz_util.h"
#include "mt/core/sha256.h"
#include "mt/inference/model.h"
#include "native_weights.h"
#include "steps.h"

namespace {

using namespace mt::inference;

constexpr int kV = 4, kH = 4, kC = 16, kA = 32, kMels = 80, kWindow = 61;

// The meta of tests/fuzz/corpus/meta/small_valid.json, int8.
const char* kMeta =
    R"j({"format_version": 1, "model": "meshtalk", "sample_rate": 16000, "fps": 30, "mel": )j"
    R"j({"sample_rate": 16000, "n_fft": 1024, "win_length": 800, "hop": 160, "n_mels": 80, )j"
    R"j("f_min": 55, "f_max": 8000, "log_offset": 1e-06, "window": "hann_periodic", )j"
    R"j("mel_scale": "htk", "norm": "none", "power": 2, "log": "ln(mel+log_offset)", )j"
    R"j("padding": "zeros_left", "frame_centre": "t*hop"}, "lookahead_ms": 100, )j"
    R"j("context_ms": 500, "audio": {"code_size": 32, "lookahead_frames": 10, )j"
    R"j("window_frames": 61}, "heads": 4, "classes": 16, "vertex_count": 4, "topology": )j"
    R"j({"vertex_count": 4, "triangle_count": 2, "triangles_sha256": )j"
    R"j("aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa"}, "masks": )j"
    R"j({"mouth": [0.5, 0.5, 0.5, 0.5], "eyelids": [0.0, 0.0, 0.0, 0.0], "upper_face": )j"
    R"j([1.0, 1.0, 1.0, 1.0]}, "lip_vertices": [0, 1], "quantized": true, "engine": "onednn"})j";

Int8Matrix matrix(int rows, int cols, uint32_t seed) {
  return Int8Matrix::quantize_rows(rows, cols, [&](int r, float* out) {
    for (int c = 0; c < cols; ++c) {
      uint32_t x = seed * 2654435761u + static_cast<uint32_t>(r * 977 + c * 131);
      x ^= x >> 13;
      out[c] = static_cast<float>(static_cast<int>(x % 200) - 100) / 400.0f;
    }
  });
}

// One scale per matrix, as the file's own qint8 tensors have.
Int8Matrix qint8(int rows, int cols, uint32_t seed) {
  const Int8Matrix m = matrix(rows, cols, seed);
  std::vector<float> bias(static_cast<size_t>(rows), 0.01f);
  return Int8Matrix::from_qint8(m.q, 0.01f, rows, cols, bias.data());
}

// The small model's file, without its checksum.
std::string valid_body() {
  auto a = std::make_shared<AudioWeights>();
  a->n_mels = kMels;
  a->channels = 8;
  a->pool = 53;
  a->window = kWindow;
  a->slope = 0.2f;
  a->first = {kMels, 5, 1, qint8(8, 5 * kMels, 1)};
  a->convs.push_back({8, 5, 1, qint8(8, 40, 2)});
  a->out = qint8(kA, 8, 3);
  a->mel_mean.assign(kMels, 0.0f);
  a->mel_std.assign(kMels, 1.0f);

  auto c = std::make_shared<ContextWeights>();
  c->layers = 2;
  c->heads = kH;
  c->hidden = 4;
  c->classes = kC;
  c->audio = kA;
  c->slope = 0.2f;
  static std::vector<float> embedding(kH * kC * 4, 0.1f);
  c->embedding = embedding.data();
  const int hd = kH * 4;
  for (int l = 0; l < 2; ++l) {
    for (int h = 0; h < kH; ++h) c->cur_q.push_back(qint8(4, (h + 1) * 4, 10 + l * kH + h));
    ContextWeights::Tap tap;
    tap.dilation = l + 1;
    tap.first = l == 0;
    tap.past = qint8(hd, (tap.first ? 1 : 2) * hd, 30 + l);
    tap.audio = qint8(hd, kA, 40 + l);
    c->taps.push_back(std::move(tap));
  }
  for (int h = 0; h < kH; ++h) c->out_q.push_back(qint8(kC, 4, 50 + h));
  c->out_audio = qint8(kH * kC, kA, 60);
  c->history = 2;

  auto d = std::make_shared<DecoderWeights>();
  d->heads = kH;
  d->classes = kC;
  d->v3 = 3 * kV;
  d->slope = 0.2f;
  d->sizes = {3 * kV, 8, 6};
  d->bottleneck = qint8(6, kH * kC + 6, 70);
  d->lstm.push_back({qint8(24, 6, 71), qint8(24, 6, 72)});
  d->up = {qint8(8, 6, 73), qint8(3 * kV, 8, 74)};
  d->enc = {qint8(8, 3 * kV, 75), qint8(6, 8, 76)};
  for (auto* v : {&d->bias, &d->expr_mean, &d->vertex_mean}) v->assign(3 * kV, 0.0f);
  for (auto* v : {&d->expr_std, &d->vertex_std}) v->assign(3 * kV, 1.0f);

  const mt::fuzz::InputFile out(nullptr, 0, ".seed.mtd");
  if (!write_native_model(out.path(), kMeta, {a, c, d}, "seed").ok()) std::abort();
  std::ifstream in(out.path(), std::ios::binary);
  std::string file((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (file.size() < 32) std::abort();
  file.resize(file.size() - 32);
  return file;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  static const std::string kBody = [] {
    std::string b = valid_body();
    // The unpatched file must load: otherwise the harness tests nothing.
    const mt::fuzz::InputFile f(nullptr, 0, ".check.mtd");
    mt::Sha256 h;
    h.update(std::span(reinterpret_cast<const uint8_t*>(b.data()), b.size()));
    const auto digest = h.finish();
    std::string whole = b + std::string(reinterpret_cast<const char*>(digest.data()), 32);
    std::ofstream(f.path(), std::ios::binary | std::ios::trunc) << whole;
    if (!Model::load(f.path()).ok()) std::abort();
    return b;
  }();
  std::string body = kBody;
  for (std::size_t i = 0; i + 5 <= size; i += 5) {
    uint32_t offset = 0;
    std::memcpy(&offset, data + i, 4);
    if (offset == 0xFFFFFFFFu) {
      body.resize(data[i + 4] * body.size() / 256);
      continue;
    }
    if (!body.empty()) body[offset % body.size()] = static_cast<char>(data[i + 4]);
  }
  mt::Sha256 h;
  h.update(std::span(reinterpret_cast<const uint8_t*>(body.data()), body.size()));
  const auto digest = h.finish();
  body.append(reinterpret_cast<const char*>(digest.data()), digest.size());
  const mt::fuzz::InputFile file(reinterpret_cast<const uint8_t*>(body.data()), body.size(),
                                 ".mtd");
  auto model = Model::load(file.path());
  if (!model.ok()) return 0;
  const Model& m = **model;
  auto audio = m.new_audio_step();
  auto context = m.new_context_step();
  auto decoder = m.new_decoder_step();
  if (!audio.ok() || !context.ok() || !decoder.ok()) return 0;
  const ModelMeta& meta = m.meta();
  std::vector<float> mel(static_cast<size_t>(meta.mel.n_mels), -13.8f);
  std::vector<float> code(static_cast<size_t>(meta.code_size));
  std::vector<float> gumbel(static_cast<size_t>(meta.heads) * meta.classes, 0.0f);
  std::vector<int64_t> codes(static_cast<size_t>(meta.heads));
  std::vector<float> templ(static_cast<size_t>(meta.vertex_count) * 3, 1.0f);
  std::vector<float> mesh(templ.size());
  if (!(*audio)->step(mel, code).ok()) std::abort();
  if (!(*context)->step(code, gumbel, codes).ok()) std::abort();
  for (int64_t c : codes)
    if (c < 0 || c >= meta.classes) std::abort();
  if (!(*decoder)->set_template(templ).ok()) return 0;
  if (!(*decoder)->step(codes, code, mesh).ok()) std::abort();
  return 0;
}
