#include "native_weights.h"

#include <cmath>

namespace mt::inference {
namespace {

uint32_t u(int v) { return static_cast<uint32_t>(v); }

// ---------------------------------------------------------------- writing

// An Int8Matrix as P.q [rows, cols], P.scale [1] and P.bias [rows]. Only the file's own
// matrices are written (per-tensor scale, rows contiguous); derived ones are rebuilt at load.
void put_matrix(NativeFileWriter& f, const std::string& p, const Int8Matrix& m) {
  std::vector<int8_t> q(static_cast<size_t>(m.rows) * m.cols);
  for (int r = 0; r < m.rows; ++r)
    std::copy_n(m.q + static_cast<size_t>(r) * m.ld, m.cols,
                q.data() + static_cast<size_t>(r) * m.cols);
  f.add(p + ".q", {u(m.rows), u(m.cols)}, std::span<const int8_t>(q));
  const float scale = m.scale.empty() ? 1.0f : m.scale.front();
  f.add(p + ".scale", {1}, std::span<const float>(&scale, 1));
  f.add(p + ".bias", {u(m.rows)}, std::span<const float>(m.bias));
}

void put_ints(NativeFileWriter& f, const std::string& name, std::vector<int32_t> v) {
  f.add(name, {u(static_cast<int>(v.size()))}, std::span<const int32_t>(v));
}

void put_floats(NativeFileWriter& f, const std::string& name, std::span<const float> v) {
  f.add(name, {u(static_cast<int>(v.size()))}, v);
}

bool one_scale(const Int8Matrix& m) {
  for (float s : m.scale)
    if (s != m.scale.front()) return false;
  return m.ld == m.cols;
}

// ---------------------------------------------------------------- reading

class Reader {
 public:
  Reader(const std::shared_ptr<const NativeFile>& f) : f_(f) {}

  Expected<Int8Matrix> matrix(const std::string& p, int rows, int cols) const {
    auto q = f_->i8(p + ".q", {u(rows), u(cols)});
    if (!q) return q.error();
    auto scale = finite(p + ".scale", {1});
    if (!scale) return scale.error();
    auto bias = finite(p + ".bias", {u(rows)});
    if (!bias) return bias.error();
    if (!std::isfinite((*scale)[0]) || (*scale)[0] <= 0.0f)
      return Error(Errc::kCorrupt, f_->path() + ": array " + p + ".scale is not positive");
    return Int8Matrix::from_qint8(q->data(), (*scale)[0], rows, cols, bias->data(), f_);
  }
  // A matrix of any shape: its dims from the file.
  Expected<Int8Matrix> matrix(const std::string& p) const {
    auto d = f_->dims_of(p + ".q");
    if (!d) return d.error();
    if (d->size() != 2 || (*d)[0] == 0 || (*d)[1] == 0 || (*d)[0] > (1u << 24) ||
        (*d)[1] > (1u << 24))
      return Error(Errc::kCorrupt, f_->path() + ": array " + p + ".q is not a matrix");
    return matrix(p, static_cast<int>((*d)[0]), static_cast<int>((*d)[1]));
  }
  Expected<std::vector<int32_t>> ints(const std::string& name, uint32_t n) const {
    auto v = f_->i32(name, {n});
    if (!v) return v.error();
    return std::vector<int32_t>(v->begin(), v->end());
  }
  Expected<std::vector<float>> floats(const std::string& name, uint32_t n) const {
    auto v = finite(name, {n});
    if (!v) return v.error();
    return std::vector<float>(v->begin(), v->end());
  }
  // Every float a model holds is finite: a NaN or an infinity is a damaged file.
  Expected<std::span<const float>> finite(const std::string& name,
                                          const std::vector<uint32_t>& dims) const {
    auto v = f_->f32(name, dims);
    if (!v) return v.error();
    for (float x : *v)
      if (!std::isfinite(x)) return bad("array " + name + " holds a value that is not finite");
    return v;
  }
  Error bad(const std::string& what) const {
    return Error(Errc::kCorrupt, f_->path() + ": " + what);
  }
  const std::shared_ptr<const NativeFile>& file() const { return f_; }

 private:
  std::shared_ptr<const NativeFile> f_;
};

#define MT_ASSIGN(lhs, expr)        \
  do {                              \
    auto mt_v = (expr);             \
    if (!mt_v) return mt_v.error(); \
    lhs = std::move(*mt_v);         \
  } while (0)

Expected<std::shared_ptr<const AudioWeights>> read_audio(const Reader& r, const ModelMeta& meta) {
  auto w = std::make_shared<AudioWeights>();
  std::vector<int32_t> s;
  MT_ASSIGN(s, r.ints("audio.sizes", 5));  // n_mels, channels, pool, window, layers
  w->n_mels = s[0];
  w->channels = s[1];
  w->pool = s[2];
  w->window = s[3];
  const int layers = s[4];
  // window and pool bound the work at load (initial_state runs `window` steps) and the state.
  if (w->n_mels != meta.mel.n_mels || w->channels < 1 || w->window != meta.window_frames ||
      w->pool < 1 || w->pool > w->window || layers < 0 || layers > 64)
    return r.bad("the audio encoder's sizes do not match the meta");
  std::vector<float> slope;
  MT_ASSIGN(slope, r.floats("audio.slope", 1));
  w->slope = slope[0];
  auto conv = [&](const std::string& p, int cin) -> Expected<AudioWeights::Conv> {
    AudioWeights::Conv c;
    std::vector<int32_t> shape;
    MT_ASSIGN(shape, r.ints(p + ".shape", 3));  // cin, taps, dilation
    c.cin = shape[0];
    c.taps = shape[1];
    c.dilation = shape[2];
    if (c.cin != cin || c.taps < 1 || c.taps > 64 || c.dilation < 1 ||
        c.dilation > meta.window_frames || c.span() >= meta.window_frames)
      return r.bad(p + " has unexpected sizes");
    MT_ASSIGN(c.lin, r.matrix(p, w->channels, c.taps * c.cin));
    return c;
  };
  MT_ASSIGN(w->first, conv("audio.first", w->n_mels));
  for (int i = 0; i < layers; ++i) {
    AudioWeights::Conv c;
    MT_ASSIGN(c, conv("audio.conv" + std::to_string(i), w->channels));
    w->convs.push_back(std::move(c));
  }
  MT_ASSIGN(w->out, r.matrix("audio.out", meta.code_size, w->channels));
  MT_ASSIGN(w->mel_mean, r.floats("audio.mel_mean", u(w->n_mels)));
  MT_ASSIGN(w->mel_std, r.floats("audio.mel_std", u(w->n_mels)));
  for (float v : w->mel_std)
    if (!(v > 0.0f)) return r.bad("audio.mel_std holds a value that is not positive");
  return std::shared_ptr<const AudioWeights>(std::move(w));
}

Expected<std::shared_ptr<const ContextWeights>> read_context(const Reader& r,
                                                             const ModelMeta& meta) {
  auto w = std::make_shared<ContextWeights>();
  std::vector<int32_t> s;
  MT_ASSIGN(s, r.ints("context.sizes", 2));  // layers, hidden
  w->layers = s[0];
  w->hidden = s[1];
  w->heads = meta.heads;
  w->classes = meta.classes;
  w->audio = meta.code_size;
  if (w->layers < 1 || w->layers > 64 || w->hidden < 1 || w->hidden > 1024)
    return r.bad("the context model's sizes are out of range");
  std::vector<float> slope;
  MT_ASSIGN(slope, r.floats("context.slope", 1));
  w->slope = slope[0];
  const int h = w->heads, d = w->hidden, hd = h * d;
  auto emb = r.finite("context.embedding", {u(h * w->classes), u(d)});
  if (!emb) return emb.error();
  w->embedding = emb->data();
  w->keep = r.file();
  std::vector<int32_t> dilations;
  MT_ASSIGN(dilations, r.ints("context.dilations", u(w->layers)));
  for (int l = 0; l < w->layers; ++l) {
    const std::string p = "context.layer" + std::to_string(l);
    for (int head = 0; head < h; ++head) {
      Int8Matrix m;
      MT_ASSIGN(m, r.matrix(p + ".cur" + std::to_string(head), d, (head + 1) * d));
      w->cur_q.push_back(std::move(m));
    }
    ContextWeights::Tap tap;
    tap.dilation = dilations[static_cast<size_t>(l)];
    tap.first = l == 0;
    if (tap.dilation < 1 || tap.dilation > 1024) return r.bad(p + " has a bad dilation");
    MT_ASSIGN(tap.past, r.matrix(p + ".past", hd, (tap.first ? 1 : 2) * hd));
    MT_ASSIGN(tap.audio, r.matrix(p + ".audio", hd, meta.code_size));
    w->history = std::max(w->history, tap.dilation);
    w->taps.push_back(std::move(tap));
  }
  for (int head = 0; head < h; ++head) {
    Int8Matrix m;
    MT_ASSIGN(m, r.matrix("context.out" + std::to_string(head), w->classes, d));
    w->out_q.push_back(std::move(m));
  }
  MT_ASSIGN(w->out_audio, r.matrix("context.out_audio", h * w->classes, meta.code_size));
  prepare_tables(*w);
  return std::shared_ptr<const ContextWeights>(std::move(w));
}

Expected<std::shared_ptr<const DecoderWeights>> read_decoder(const Reader& r,
                                                             const ModelMeta& meta) {
  auto w = std::make_shared<DecoderWeights>();
  w->heads = meta.heads;
  w->classes = meta.classes;
  w->v3 = static_cast<int>(meta.vertex_count * 3);
  auto sizes_dims = r.file()->dims_of("decoder.sizes");
  if (!sizes_dims) return sizes_dims.error();
  if (sizes_dims->size() != 1 || (*sizes_dims)[0] < 2 || (*sizes_dims)[0] > 16)
    return r.bad("decoder.sizes is not a short list");
  std::vector<int32_t> sizes;
  MT_ASSIGN(sizes, r.ints("decoder.sizes", (*sizes_dims)[0]));
  w->sizes.assign(sizes.begin(), sizes.end());
  for (int v : w->sizes)
    if (v < 1 || v > (1 << 24)) return r.bad("decoder.sizes holds a size out of range");
  if (w->sizes.front() != w->v3)
    return r.bad("the decoder's template code does not start with V*3");
  std::vector<int32_t> flags;
  MT_ASSIGN(flags, r.ints("decoder.flags", 2));  // lstm layers, lstm residual
  w->lstm_residual = flags[1] != 0;
  std::vector<float> slope;
  MT_ASSIGN(slope, r.floats("decoder.slope", 1));
  w->slope = slope[0];
  const int n = w->sizes.back();
  if (flags[0] < 1 || flags[0] > 16) return r.bad("the decoder's LSTM layer count is out of range");
  MT_ASSIGN(w->bottleneck, r.matrix("decoder.bottleneck", n, meta.heads * meta.classes + n));
  for (int l = 0; l < flags[0]; ++l) {
    const std::string p = "decoder.lstm" + std::to_string(l);
    DecoderWeights::Lstm cell;
    MT_ASSIGN(cell.ih, r.matrix(p + ".ih", 4 * n, n));
    MT_ASSIGN(cell.hh, r.matrix(p + ".hh", 4 * n, n));
    w->lstm.push_back(std::move(cell));
  }
  // up mirrors the encoder: n -> sizes[k-1] -> ... -> sizes[1] -> V*3.
  const size_t k = w->sizes.size() - 1;
  for (size_t i = 0; i < k; ++i) {
    const int rows = w->sizes[k - 1 - i], cols = w->sizes[k - i];
    Int8Matrix m;
    MT_ASSIGN(m, r.matrix("decoder.up" + std::to_string(i), rows, cols));
    w->up.push_back(std::move(m));
  }
  for (size_t i = 0; i < k; ++i) {
    Int8Matrix m;
    MT_ASSIGN(m, r.matrix("decoder.enc" + std::to_string(i), w->sizes[i + 1], w->sizes[i]));
    w->enc.push_back(std::move(m));
  }
  const uint32_t v3 = u(w->v3);
  MT_ASSIGN(w->bias, r.floats("decoder.bias", v3));
  MT_ASSIGN(w->expr_mean, r.floats("decoder.expr_mean", v3));
  MT_ASSIGN(w->expr_std, r.floats("decoder.expr_std", v3));
  MT_ASSIGN(w->vertex_mean, r.floats("decoder.vertex_mean", v3));
  MT_ASSIGN(w->vertex_std, r.floats("decoder.vertex_std", v3));
  for (float v : w->vertex_std)
    if (!(v > 0.0f)) return r.bad("decoder.vertex_std holds a value that is not positive");
  return std::shared_ptr<const DecoderWeights>(std::move(w));
}

#undef MT_ASSIGN

}  // namespace

Status write_native_model(const std::string& path, std::string_view meta_json,
                          const NativeWeights& w, const std::string& source_sha256) {
  if (!w.audio || !w.context || !w.decoder || !w.context->int8() || w.decoder->enc.empty())
    return Error(Errc::kNotSupported,
                 path +
                     ": a device model file holds an int8 MeshTalk model (all of its audio "
                     "encoder, context model and decoder int8)");
  NativeFileWriter f;
  const AudioWeights& a = *w.audio;
  put_ints(f, "audio.sizes",
           {a.n_mels, a.channels, a.pool, a.window, static_cast<int32_t>(a.convs.size())});
  put_floats(f, "audio.slope", std::span<const float>(&a.slope, 1));
  auto conv = [&](const std::string& p, const AudioWeights::Conv& c) {
    put_ints(f, p + ".shape", {c.cin, c.taps, c.dilation});
    put_matrix(f, p, c.lin);
  };
  conv("audio.first", a.first);
  for (size_t i = 0; i < a.convs.size(); ++i) conv("audio.conv" + std::to_string(i), a.convs[i]);
  put_matrix(f, "audio.out", a.out);
  put_floats(f, "audio.mel_mean", a.mel_mean);
  put_floats(f, "audio.mel_std", a.mel_std);

  const ContextWeights& c = *w.context;
  put_ints(f, "context.sizes", {c.layers, c.hidden});
  put_floats(f, "context.slope", std::span<const float>(&c.slope, 1));
  f.add("context.embedding", {u(c.heads * c.classes), u(c.hidden)},
        std::span<const float>(c.embedding, static_cast<size_t>(c.heads) * c.classes * c.hidden));
  std::vector<int32_t> dilations;
  for (const ContextWeights::Tap& t : c.taps) dilations.push_back(t.dilation);
  put_ints(f, "context.dilations", dilations);
  for (int l = 0; l < c.layers; ++l) {
    const std::string p = "context.layer" + std::to_string(l);
    for (int h = 0; h < c.heads; ++h)
      put_matrix(f, p + ".cur" + std::to_string(h), c.cur_q[static_cast<size_t>(l * c.heads + h)]);
    put_matrix(f, p + ".past", c.taps[static_cast<size_t>(l)].past);
    put_matrix(f, p + ".audio", c.taps[static_cast<size_t>(l)].audio);
  }
  for (int h = 0; h < c.heads; ++h)
    put_matrix(f, "context.out" + std::to_string(h), c.out_q[static_cast<size_t>(h)]);
  put_matrix(f, "context.out_audio", c.out_audio);

  const DecoderWeights& d = *w.decoder;
  put_ints(f, "decoder.sizes", std::vector<int32_t>(d.sizes.begin(), d.sizes.end()));
  put_ints(f, "decoder.flags", {static_cast<int32_t>(d.lstm.size()), d.lstm_residual ? 1 : 0});
  put_floats(f, "decoder.slope", std::span<const float>(&d.slope, 1));
  put_matrix(f, "decoder.bottleneck", d.bottleneck);
  for (size_t l = 0; l < d.lstm.size(); ++l) {
    put_matrix(f, "decoder.lstm" + std::to_string(l) + ".ih", d.lstm[l].ih);
    put_matrix(f, "decoder.lstm" + std::to_string(l) + ".hh", d.lstm[l].hh);
  }
  for (size_t i = 0; i < d.up.size(); ++i) put_matrix(f, "decoder.up" + std::to_string(i), d.up[i]);
  for (size_t i = 0; i < d.enc.size(); ++i)
    put_matrix(f, "decoder.enc" + std::to_string(i), d.enc[i]);
  put_floats(f, "decoder.bias", d.bias);
  put_floats(f, "decoder.expr_mean", d.expr_mean);
  put_floats(f, "decoder.expr_std", d.expr_std);
  put_floats(f, "decoder.vertex_mean", d.vertex_mean);
  put_floats(f, "decoder.vertex_std", d.vertex_std);

  std::vector<const Int8Matrix*> all{&a.first.lin, &a.out, &c.out_audio, &d.bottleneck};
  for (const auto& x : a.convs) all.push_back(&x.lin);
  for (const auto& x : c.cur_q) all.push_back(&x);
  for (const auto& x : c.out_q) all.push_back(&x);
  for (const auto& t : c.taps) all.insert(all.end(), {&t.past, &t.audio});
  for (const auto& l : d.lstm) all.insert(all.end(), {&l.ih, &l.hh});
  for (const auto& x : d.up) all.push_back(&x);
  for (const auto& x : d.enc) all.push_back(&x);
  for (const Int8Matrix* m : all)
    if (!one_scale(*m))
      return Error(Errc::kInternal, path +
                                        ": a weight matrix with per-row scales (not a file's "
                                        "own qint8 tensor)");
  std::vector<int8_t> sha(source_sha256.begin(), source_sha256.end());
  f.add("source.sha256", {u(static_cast<int>(sha.size()))}, std::span<const int8_t>(sha));
  return f.write(path, meta_json);
}

Expected<NativeWeights> read_native_model(const std::shared_ptr<const NativeFile>& file,
                                          const ModelMeta& meta) {
  if (meta.kind != ModelKind::kMeshTalk || !meta.quantized)
    return Error(Errc::kCorrupt, file->path() +
                                     ": a device model file of a model that is not an "
                                     "int8 MeshTalk model");
  const Reader r(file);
  NativeWeights w;
  auto audio = read_audio(r, meta);
  if (!audio) return audio.error();
  w.audio = *audio;
  auto context = read_context(r, meta);
  if (!context) return context.error();
  w.context = *context;
  auto decoder = read_decoder(r, meta);
  if (!decoder) return decoder.error();
  w.decoder = *decoder;
  return w;
}

std::string native_model_source(const NativeFile& file) {
  if (!file.has("source.sha256")) return "";
  auto v = file.i8("source.sha256", {});
  if (!v) return "";
  return std::string(v->begin(), v->end());
}

}  // namespace mt::inference
