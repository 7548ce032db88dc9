// meta.json of a model file: parsing and validation (no libtorch here).
#include <algorithm>
#include <cstring>
#include <nlohmann/json.hpp>

#include "mt/core/sha256.h"
#include "mt/inference/model.h"

namespace mt::inference {
namespace {

using nlohmann::json;

class MetaReader {
 public:
  MetaReader(const json& j, const std::string& origin) : j_(j), origin_(origin) {}

  Error bad(const std::string& what) const {
    return Error(Errc::kBadFormat, origin_ + ": meta.json: " + what);
  }

  // j[key] as T, or an error naming the key.
  template <typename T>
  Expected<T> get(const json& obj, const char* key, const std::string& path) const {
    auto it = obj.find(key);
    if (it == obj.end()) return bad("missing key " + path + key);
    try {
      return it->template get<T>();
    } catch (const json::exception&) {
      return bad(path + key + " has the wrong type (" + std::string(it->type_name()) + ")");
    }
  }

  const json& root() const { return j_; }

 private:
  const json& j_;
  std::string origin_;
};

#define MT_META_GET(var, T, obj, key, path) \
  auto var##_or = r.get<T>(obj, key, path); \
  if (!var##_or) return var##_or.error();   \
  auto var = *var##_or

}  // namespace

int64_t ModelMeta::frames_for_mel(int64_t mel_frames) const {
  // The largest t + 1 with mel_of_frame(t) + lookahead_frames < mel_frames.
  int64_t lo = 0, hi = mel_frames + 1;
  while (lo < hi) {
    const int64_t mid = (lo + hi) / 2;
    if (mel_of_frame(mid) + lookahead_frames < mel_frames)
      lo = mid + 1;
    else
      hi = mid;
  }
  return lo;
}

std::string topology_sha256(std::span<const uint32_t> triangles) {
  Sha256 h;
  uint8_t le[4];
  for (uint32_t v : triangles) {
    for (int i = 0; i < 4; ++i) le[i] = static_cast<uint8_t>(v >> (8 * i));
    h.update(le);
  }
  return h.finish_hex();
}

std::string choose_engine(const std::vector<std::string>& available) {
  for (const char* e : {"onednn", "x86", "fbgemm", "qnnpack"})
    if (std::find(available.begin(), available.end(), e) != available.end()) return e;
  return "";
}

Expected<ModelMeta> parse_model_meta(const std::string& text, const std::string& origin) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    return Error(Errc::kBadFormat, origin + ": meta.json is not JSON: " + e.what());
  }
  if (!j.is_object()) return Error(Errc::kBadFormat, origin + ": meta.json is not an object");
  MetaReader r(j, origin);
  ModelMeta m;
  m.json = text;
  MT_META_GET(version, int, j, "format_version", "");
  if (version != kModelFormatVersion)
    return r.bad("format_version " + std::to_string(version) + ", this runtime reads " +
                 std::to_string(kModelFormatVersion) +
                 " (re-export the model with this "
                 "version's training/export.py)");
  m.format_version = version;
  MT_META_GET(kind, std::string, j, "model", "");
  if (kind == "meshtalk")
    m.kind = ModelKind::kMeshTalk;
  else if (kind == "regression_baseline")
    m.kind = ModelKind::kRegressionBaseline;
  else
    return r.bad("model \"" + kind + "\" is neither meshtalk nor regression_baseline");
  MT_META_GET(rate, int, j, "sample_rate", "");
  MT_META_GET(fps, int, j, "fps", "");
  if (rate != 16000) return r.bad("sample_rate " + std::to_string(rate) + ", expected 16000");
  if (fps <= 0 || fps > 240) return r.bad("fps " + std::to_string(fps) + " out of range");
  m.sample_rate = rate;
  m.fps = fps;

  auto mel_it = j.find("mel");
  if (mel_it == j.end() || !mel_it->is_object()) return r.bad("missing object mel");
  // The mel settings must be exactly the ones this runtime computes: compare the whole
  // object with MelSettings::to_json() of the values it names.
  MelSettings mel;
  {
    const json& mj = *mel_it;
    MT_META_GET(sr, int, mj, "sample_rate", "mel.");
    MT_META_GET(n_fft, int, mj, "n_fft", "mel.");
    MT_META_GET(win, int, mj, "win_length", "mel.");
    MT_META_GET(hop, int, mj, "hop", "mel.");
    MT_META_GET(n_mels, int, mj, "n_mels", "mel.");
    MT_META_GET(f_min, double, mj, "f_min", "mel.");
    MT_META_GET(f_max, double, mj, "f_max", "mel.");
    MT_META_GET(off, double, mj, "log_offset", "mel.");
    mel.sample_rate = sr;
    mel.n_fft = n_fft;
    mel.win_length = win;
    mel.hop = hop;
    mel.n_mels = n_mels;
    mel.f_min = f_min;
    mel.f_max = f_max;
    mel.log_offset = off;
    if (Status s = validate(mel); !s.ok()) return r.bad("mel: " + s.error().message());
    json ours = json::parse(mel.to_json());
    if (ours != mj)
      return r.bad("mel settings " + mj.dump() +
                   " differ from what this runtime computes: " + ours.dump());
  }
  m.mel = mel;
  if (mel.sample_rate != rate) return r.bad("mel.sample_rate differs from sample_rate");

  MT_META_GET(la_ms, int, j, "lookahead_ms", "");
  MT_META_GET(ctx_ms, int, j, "context_ms", "");
  m.lookahead_ms = la_ms;
  m.context_ms = ctx_ms;
  auto audio_it = j.find("audio");
  if (audio_it == j.end() || !audio_it->is_object()) return r.bad("missing object audio");
  MT_META_GET(code, int, *audio_it, "code_size", "audio.");
  MT_META_GET(la, int, *audio_it, "lookahead_frames", "audio.");
  if (code <= 0) return r.bad("audio.code_size must be positive");
  if (la < 0 || la * mel.hop * 1000 != la_ms * mel.sample_rate)
    return r.bad("audio.lookahead_frames " + std::to_string(la) + " does not match lookahead_ms " +
                 std::to_string(la_ms));
  m.code_size = code;
  m.lookahead_frames = la;
  MT_META_GET(window, int, *audio_it, "window_frames", "audio.");
  if (window <= la) return r.bad("audio.window_frames " + std::to_string(window) + " too small");
  m.window_frames = window;
  // j(t) = floor((2·sample_rate·t + hop·fps) / (2·hop·fps)): frame t's nearest mel frame.
  m.visual_to_mel_num = 2 * rate;
  m.visual_to_mel_half = mel.hop * fps;
  m.visual_to_mel_den = 2 * mel.hop * fps;

  if (m.kind == ModelKind::kMeshTalk) {
    MT_META_GET(h, int, j, "heads", "");
    MT_META_GET(c, int, j, "classes", "");
    if (h <= 0 || h > 1024 || c <= 1 || c > 65536)
      return r.bad("heads " + std::to_string(h) + " / classes " + std::to_string(c) +
                   " out of range");
    m.heads = h;
    m.classes = c;
  }
  MT_META_GET(v, uint32_t, j, "vertex_count", "");
  if (v == 0) return r.bad("vertex_count is 0");
  m.vertex_count = v;
  auto topo_it = j.find("topology");
  if (topo_it == j.end() || !topo_it->is_object()) return r.bad("missing object topology");
  MT_META_GET(tv, uint32_t, *topo_it, "vertex_count", "topology.");
  MT_META_GET(tc, uint32_t, *topo_it, "triangle_count", "topology.");
  MT_META_GET(sha, std::string, *topo_it, "triangles_sha256", "topology.");
  if (tv != v) return r.bad("topology.vertex_count differs from vertex_count");
  if (sha.size() != 64) return r.bad("topology.triangles_sha256 is not a SHA-256 hex digest");
  m.triangle_count = tc;
  m.triangles_sha256 = sha;

  auto masks_it = j.find("masks");
  if (masks_it == j.end() || !masks_it->is_object()) return r.bad("missing object masks");
  for (auto [name, dst] : {std::pair{"mouth", &m.mouth}, std::pair{"eyelids", &m.eyelids},
                           std::pair{"upper_face", &m.upper_face}}) {
    MT_META_GET(w, std::vector<float>, *masks_it, name, "masks.");
    if (w.size() != v)
      return r.bad(std::string("masks.") + name + " has " + std::to_string(w.size()) +
                   " weights for " + std::to_string(v) + " vertices");
    *dst = std::move(w);
  }
  MT_META_GET(lips, std::vector<uint32_t>, j, "lip_vertices", "");
  for (uint32_t i : lips)
    if (i >= v) return r.bad("lip_vertices holds " + std::to_string(i) + " >= vertex_count");
  if (lips.empty()) return r.bad("lip_vertices is empty");
  m.lip_vertices = std::move(lips);

  MT_META_GET(quantized, bool, j, "quantized", "");
  m.quantized = quantized;
  if (auto e = j.find("engine"); e != j.end() && e->is_string()) m.engine = e->get<std::string>();
  if (m.quantized && m.engine.empty()) return r.bad("quantized but no engine recorded");
  if (auto t = j.find("training"); t != j.end() && t->is_object()) {
    if (auto c = t->find("config"); c != t->end() && c->is_string())
      m.config_name = c->get<std::string>();
  }
  return m;
}

}  // namespace mt::inference
