// meta.json of a model file: parsing and validation (no libtorch here).
#include <algorithm>
#include <cmath>
#include <cstdint>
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

  // obj[key] as a whole number in [lo, hi], or an error naming the key, its value and the
  // range. nlohmann's get<int>() would truncate 4294967306 to 10 and cast 3e9 with undefined
  // behaviour; here every value is read as int64 first (a JSON number with a fraction or
  // beyond int64 is refused).
  Expected<int64_t> get_int(const json& obj, const char* key, const std::string& path,
                            int64_t lo, int64_t hi) const {
    auto it = obj.find(key);
    if (it == obj.end()) return bad("missing key " + path + key);
    return as_int(*it, path + key, lo, hi);
  }

  Expected<int64_t> as_int(const json& v, const std::string& name, int64_t lo,
                           int64_t hi) const {
    const std::string range = " is out of range [" + std::to_string(lo) + ", " +
                              std::to_string(hi) + "]";
    int64_t x = 0;
    if (v.is_number_unsigned()) {
      const uint64_t u = v.get<uint64_t>();
      if (u > static_cast<uint64_t>(hi)) return bad(name + " " + v.dump() + range);
      x = static_cast<int64_t>(u);
    } else if (v.is_number_integer()) {
      x = v.get<int64_t>();
    } else if (v.is_number_float()) {
      const double d = v.get<double>();
      if (!std::isfinite(d) || d != std::floor(d))
        return bad(name + " " + v.dump() + " is not a whole number");
      // Compared as doubles: only values inside [lo, hi] are converted.
      if (d < static_cast<double>(lo) || d > static_cast<double>(hi))
        return bad(name + " " + v.dump() + range);
      x = static_cast<int64_t>(d);
    } else {
      return bad(name + " has the wrong type (" + std::string(v.type_name()) + ")");
    }
    if (x < lo || x > hi) return bad(name + " " + v.dump() + range);
    return x;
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

// A whole number in [lo, hi] (see get_int), as int.
#define MT_META_INT(var, obj, key, path, lo, hi)        \
  auto var##_or = r.get_int(obj, key, path, lo, hi);    \
  if (!var##_or) return var##_or.error();               \
  const int var = static_cast<int>(*var##_or)

// Bounds on every count of meta.json (issue 21): far above any model this runtime trains, far
// below what would overflow the arithmetic on them (int64 here, int in ModelMeta) or ask for
// memory no device has. window_frames × n_mels floats is one audio window (at most 40 MiB).
constexpr int64_t kMaxHop = 16000;               // samples: one second at 16 kHz
constexpr int64_t kMaxMels = 1024;
constexpr int64_t kMaxLookaheadMs = 10000;
constexpr int64_t kMaxContextMs = 60000;
constexpr int64_t kMaxCodeSize = 65536;
constexpr int64_t kMaxLookaheadFrames = 1000;    // 10 s of mel frames at the 10 ms hop
constexpr int64_t kMaxWindowFrames = 10000;
constexpr int64_t kMaxHeads = 1024;
constexpr int64_t kMaxClasses = 65536;
constexpr int64_t kMaxVertices = 1 << 24;        // what a shm segment carries (shm_layout.h)
constexpr int64_t kMaxTriangles = 1 << 26;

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
  MT_META_INT(rate, j, "sample_rate", "", 1, INT32_MAX);
  MT_META_INT(fps, j, "fps", "", 1, 240);
  if (rate != 16000) return r.bad("sample_rate " + std::to_string(rate) + ", expected 16000");
  m.sample_rate = rate;
  m.fps = fps;

  auto mel_it = j.find("mel");
  if (mel_it == j.end() || !mel_it->is_object()) return r.bad("missing object mel");
  // The mel settings must be exactly the ones this runtime computes: compare the whole
  // object with MelSettings::to_json() of the values it names.
  MelSettings mel;
  {
    const json& mj = *mel_it;
    MT_META_INT(sr, mj, "sample_rate", "mel.", 1, INT32_MAX);
    if (sr != rate) return r.bad("mel.sample_rate differs from sample_rate");
    MT_META_INT(n_fft, mj, "n_fft", "mel.", 2, 1 << 20);
    MT_META_INT(win, mj, "win_length", "mel.", 2, 1 << 20);
    MT_META_INT(hop, mj, "hop", "mel.", 1, kMaxHop);
    MT_META_INT(n_mels, mj, "n_mels", "mel.", 1, kMaxMels);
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

  MT_META_INT(la_ms, j, "lookahead_ms", "", 0, kMaxLookaheadMs);
  MT_META_INT(ctx_ms, j, "context_ms", "", 0, kMaxContextMs);
  m.lookahead_ms = la_ms;
  m.context_ms = ctx_ms;
  auto audio_it = j.find("audio");
  if (audio_it == j.end() || !audio_it->is_object()) return r.bad("missing object audio");
  MT_META_INT(code, *audio_it, "code_size", "audio.", 1, kMaxCodeSize);
  MT_META_INT(la, *audio_it, "lookahead_frames", "audio.", 0, kMaxLookaheadFrames);
  // In int64: with the bounds above at most 1000 · 16000 · 1000 and 10000 · 2^31.
  if (int64_t{la} * mel.hop * 1000 != int64_t{la_ms} * mel.sample_rate)
    return r.bad("audio.lookahead_frames " + std::to_string(la) + " does not match lookahead_ms " +
                 std::to_string(la_ms) + " (lookahead_frames · hop · 1000 must equal " +
                 "lookahead_ms · sample_rate)");
  m.code_size = code;
  m.lookahead_frames = la;
  MT_META_INT(window, *audio_it, "window_frames", "audio.", int64_t{la} + 1, kMaxWindowFrames);
  m.window_frames = window;
  // j(t) = floor((2·sample_rate·t + hop·fps) / (2·hop·fps)): frame t's nearest mel frame.
  // At most 2 · 16000 · 240: no overflow in int.
  m.visual_to_mel_num = 2 * rate;
  m.visual_to_mel_half = mel.hop * fps;
  m.visual_to_mel_den = 2 * mel.hop * fps;

  if (m.kind == ModelKind::kMeshTalk) {
    MT_META_INT(h, j, "heads", "", 1, kMaxHeads);
    MT_META_INT(c, j, "classes", "", 2, kMaxClasses);
    m.heads = h;
    m.classes = c;
  }
  MT_META_INT(v_int, j, "vertex_count", "", 1, kMaxVertices);
  const auto v = static_cast<uint32_t>(v_int);
  m.vertex_count = v;
  auto topo_it = j.find("topology");
  if (topo_it == j.end() || !topo_it->is_object()) return r.bad("missing object topology");
  MT_META_INT(tv, *topo_it, "vertex_count", "topology.", 1, kMaxVertices);
  MT_META_INT(tc, *topo_it, "triangle_count", "topology.", 1, kMaxTriangles);
  MT_META_GET(sha, std::string, *topo_it, "triangles_sha256", "topology.");
  if (static_cast<uint32_t>(tv) != v)
    return r.bad("topology.vertex_count differs from vertex_count");
  if (sha.size() != 64) return r.bad("topology.triangles_sha256 is not a SHA-256 hex digest");
  m.triangle_count = static_cast<uint32_t>(tc);
  m.triangles_sha256 = sha;

  auto masks_it = j.find("masks");
  if (masks_it == j.end() || !masks_it->is_object()) return r.bad("missing object masks");
  for (auto [name, dst] : {std::pair{"mouth", &m.mouth}, std::pair{"eyelids", &m.eyelids},
                           std::pair{"upper_face", &m.upper_face}}) {
    const std::string key = std::string("masks.") + name;
    auto it = masks_it->find(name);
    if (it == masks_it->end()) return r.bad("missing key " + key);
    if (!it->is_array()) return r.bad(key + " has the wrong type (" + it->type_name() + ")");
    if (it->size() != v)
      return r.bad(key + " has " + std::to_string(it->size()) + " weights for " +
                   std::to_string(v) + " vertices");
    std::vector<float> w;
    w.reserve(v);
    for (std::size_t i = 0; i < it->size(); ++i) {
      const json& x = (*it)[i];
      if (!x.is_number())
        return r.bad(key + "[" + std::to_string(i) + "] has the wrong type (" + x.type_name() +
                     ")");
      const double d = x.get<double>();
      if (!std::isfinite(d) || d < 0.0 || d > 1.0)
        return r.bad(key + "[" + std::to_string(i) + "] " + x.dump() +
                     " is out of range [0, 1]");
      w.push_back(static_cast<float>(d));
    }
    *dst = std::move(w);
  }
  auto lips_it = j.find("lip_vertices");
  if (lips_it == j.end()) return r.bad("missing key lip_vertices");
  if (!lips_it->is_array())
    return r.bad("lip_vertices has the wrong type (" + std::string(lips_it->type_name()) + ")");
  if (lips_it->empty()) return r.bad("lip_vertices is empty");
  if (lips_it->size() > v)
    return r.bad("lip_vertices has " + std::to_string(lips_it->size()) + " entries for " +
                 std::to_string(v) + " vertices");
  std::vector<uint32_t> lips;
  lips.reserve(lips_it->size());
  for (std::size_t i = 0; i < lips_it->size(); ++i) {
    auto x = r.as_int((*lips_it)[i], "lip_vertices[" + std::to_string(i) + "]", 0,
                      int64_t{v} - 1);
    if (!x) return x.error();
    lips.push_back(static_cast<uint32_t>(*x));
  }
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
