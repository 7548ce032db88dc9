// Model loading and the whole-sequence path (libtorch).
#include "torch_model.h"

#include <ATen/Context.h>
#include <ATen/Parallel.h>
#include <caffe2/serialize/inline_container.h>
#include <dlfcn.h>

#include <algorithm>
#include <cctype>
#include <cstring>

#include "mt/core/log.h"
#include "mt/core/posix.h"

namespace mt::inference {
namespace {

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::optional<at::QEngine> qengine_of(const std::string& name) {
  for (at::QEngine e : at::globalContext().supportedQEngines())
    if (e != at::QEngine::NoQEngine && lower(c10::toString(e)) == name) return e;
  return std::nullopt;
}

// meta.json straight from the archive, before the module (and its packed int8 weights,
// which need the engine set first) is loaded.
Expected<std::string> read_meta(const std::string& path) {
  try {
    caffe2::serialize::PyTorchStreamReader reader(path);
    if (!reader.hasRecord("extra/meta.json"))
      return Error(Errc::kCorrupt, path +
                                            ": no meta.json in the model file (not exported "
                                            "by training/export.py?)");
    auto [data, size] = reader.getRecord("extra/meta.json");
    return std::string(static_cast<const char*>(data.get()), size);
  } catch (const std::exception& e) {
    return Error(Errc::kCorrupt,
                      path + ": not a TorchScript model file (" + torch_message(e) + ")");
  }
}

// libtorch's set_num_threads does not reach OpenBLAS (Debian's torch uses it through libblas),
// whose own threads then fight the caller's for the cores: a 6,706-vertex decoder step took
// 9.7 ms instead of 1.6 ms on 2 busy cores. Set OpenBLAS's thread count too, when it is the
// BLAS in this process.
void set_blas_threads(int n) {
  using SetThreads = void (*)(int);
  if (auto f = reinterpret_cast<SetThreads>(::dlsym(RTLD_DEFAULT, "openblas_set_num_threads")))
    f(n);
}

// An Int8Matrix reading a qint8 weight tensor [rows, cols] (per tensor, zero point 0) in place:
// the tensor the module holds, kept alive by the matrix, not a copy.
Int8Matrix qint8_matrix(const torch::Tensor& qw, const torch::Tensor& bias) {
  auto held = std::make_shared<const torch::Tensor>(qw.contiguous());
  const auto* q = reinterpret_cast<const int8_t*>(held->data_ptr<c10::qint8>());
  return Int8Matrix::from_qint8(q, static_cast<float>(qw.q_scale()), static_cast<int>(qw.size(0)),
                                static_cast<int>(qw.size(1)),
                                bias.defined() ? bias.data_ptr<float>() : nullptr, held);
}

// A Linear of the int8 file as an Int8Matrix: dynamic quantization's qint8 weight (per tensor,
// zero point 0) as it is, from the module's packed parameters.
Int8Matrix int8_linear(const torch::jit::Module& linear, const std::string& what) {
  if (!linear.hasattr("_packed_params"))
    throw std::runtime_error(what + " is not a dynamically quantized Linear");
  auto wb = linear.attr("_packed_params").toModule().run_method("_weight_bias").toTuple();
  const torch::Tensor qw = wb->elements()[0].toTensor();
  if (qw.scalar_type() != torch::kQInt8 || qw.qscheme() != at::kPerTensorAffine ||
      qw.q_zero_point() != 0 || qw.dim() != 2)
    throw std::runtime_error(what + ": not a per-tensor symmetric qint8 weight");
  torch::Tensor b;
  if (!wb->elements()[1].isNone())
    b = wb->elements()[1].toTensor().to(torch::kFloat32).contiguous();
  return qint8_matrix(qw, b);
}

// The native context step's weights (context_heads.h). Float files: the ContextModel's
// pack_step() attributes (stacked per-head weights) and its code embedding (float32: nn.Embedding
// is never quantized); nullptr when the file was exported without pack_step (TorchScript runs
// the step). int8 files: everything from the file's own qint8 Linears (the per-head `cur` and
// `out` ones, the past taps and audio terms), so the export needs no float copies; files that
// still carry the float attributes have them dropped (16 MB at the default size).
Expected<std::shared_ptr<const ContextWeights>> native_context_weights(Model::Impl& impl,
                                                                       const ModelMeta& meta) {
  const std::string& path = impl.path;
  try {
    if (!impl.module.hasattr("context"))
      return Error(Errc::kCorrupt, path + ": exports context_bases but has no context model");
    torch::jit::Module ctx = impl.module.attr("context").toModule();
    for (const char* a : {"step_cur_w", "step_cur_b", "step_out_w", "step_out_b", "slope", "emb",
                          "layers", "out", "out_audio"})
      if (!ctx.hasattr(a))
        return Error(Errc::kCorrupt, path + ": the context model lacks " + std::string(a));
    const torch::Tensor emb =
        ctx.attr("emb").toModule().attr("weight").toTensor().to(torch::kFloat32).contiguous();
    torch::jit::Module layers = ctx.attr("layers").toModule();
    int64_t l = 0;
    while (layers.hasattr(std::to_string(l))) ++l;
    const int64_t h = meta.heads, c = meta.classes, d = emb.dim() == 2 ? emb.size(1) : 0;
    if (d < 1 || d > 1024 || l < 1 || emb.size(0) != h * c)
      return Error(Errc::kCorrupt, path + ": the context model's code embedding is " +
                                            c10::str(emb.sizes()) + ", not [H·C, D ≤ 1024] for H=" +
                                            std::to_string(h) + ", C=" + std::to_string(c));
    auto w = std::make_shared<ContextWeights>();
    w->layers = static_cast<int>(l);
    w->heads = static_cast<int>(h);
    w->hidden = static_cast<int>(d);
    w->classes = static_cast<int>(c);
    w->audio = meta.code_size;
    w->slope = static_cast<float>(ctx.attr("slope").toDouble());
    w->embedding = emb.data_ptr<float>();
    const int hd = static_cast<int>(h * d);
    auto is = [](const torch::Tensor& t, std::vector<int64_t> shape) {
      return t.sizes() == c10::IntArrayRef(shape);
    };
    if (!meta.quantized) {
      std::vector<torch::Tensor> keep{emb};
      auto tensor = [&](const char* name) {
        torch::Tensor t = ctx.attr(name).toTensor().to(torch::kFloat32).contiguous();
        keep.push_back(t);
        return t;
      };
      const torch::Tensor cur_w = tensor("step_cur_w");
      if (cur_w.numel() == 0) return std::shared_ptr<const ContextWeights>{};
      const torch::Tensor cur_b = tensor("step_cur_b");
      const torch::Tensor out_w = tensor("step_out_w");
      const torch::Tensor out_b = tensor("step_out_b");
      if (!is(cur_w, {l, h, d, h * d}) || !is(cur_b, {l, h, d}) || !is(out_w, {h, c, d}) ||
          !is(out_b, {h, c}))
        return Error(Errc::kCorrupt,
                          path +
                              ": the context model's packed step weights have unexpected "
                              "shapes (step_cur_w " +
                              c10::str(cur_w.sizes()) + ", step_out_w " +
                              c10::str(out_w.sizes()) + " for " + std::to_string(l) +
                              " layers, H=" + std::to_string(h) + ", C=" + std::to_string(c) +
                              ", D=" + std::to_string(d) + ")");
      w->cur_w = cur_w.data_ptr<float>();
      w->cur_b = cur_b.data_ptr<float>();
      w->out_w = out_w.data_ptr<float>();
      w->out_b = out_b.data_ptr<float>();
      impl.native_tensors = std::move(keep);
      return std::shared_ptr<const ContextWeights>(std::move(w));
    }
    // int8: the head loop, the taps and the audio terms from the file's qint8 Linears.
    int history = 0;
    for (int64_t li = 0; li < l; ++li) {
      const std::string name = std::to_string(li);
      torch::jit::Module layer = layers.attr(name).toModule();
      torch::jit::Module cur = layer.attr("cur").toModule();
      for (int64_t hh = 0; hh < h; ++hh) {
        const std::string what = "context layer " + name + " head " + std::to_string(hh);
        if (!cur.hasattr(std::to_string(hh)))
          return Error(Errc::kCorrupt, path + ": " + what + " is missing");
        w->cur_q.push_back(int8_linear(cur.attr(std::to_string(hh)).toModule(), what));
        if (w->cur_q.back().rows != d || w->cur_q.back().cols != (hh + 1) * d)
          return Error(Errc::kCorrupt, path + ": " + what + " has unexpected sizes");
      }
      ContextWeights::Tap tap;
      tap.dilation = static_cast<int>(layer.attr("dilation").toInt());
      tap.first = layer.attr("first").toBool();
      tap.past = int8_linear(layer.attr("past").toModule(), "context layer " + name + " past");
      tap.audio = int8_linear(layer.attr("audio").toModule(), "context layer " + name + " audio");
      if (tap.first != (li == 0) || tap.dilation < 1 || tap.past.rows != hd ||
          tap.past.cols != (tap.first ? 1 : 2) * hd || tap.audio.rows != hd ||
          tap.audio.cols != meta.code_size)
        return Error(Errc::kCorrupt,
                          path + ": context layer " + name + " has unexpected sizes or dilation");
      history = std::max(history, tap.dilation);
      w->taps.push_back(std::move(tap));
    }
    torch::jit::Module out = ctx.attr("out").toModule();
    for (int64_t hh = 0; hh < h; ++hh) {
      const std::string what = "context output head " + std::to_string(hh);
      if (!out.hasattr(std::to_string(hh)))
        return Error(Errc::kCorrupt, path + ": " + what + " is missing");
      w->out_q.push_back(int8_linear(out.attr(std::to_string(hh)).toModule(), what));
      if (w->out_q.back().rows != c || w->out_q.back().cols != d)
        return Error(Errc::kCorrupt, path + ": " + what + " has unexpected sizes");
    }
    w->out_audio = int8_linear(ctx.attr("out_audio").toModule(), "context out_audio");
    if (w->out_audio.rows != h * c || w->out_audio.cols != meta.code_size)
      return Error(Errc::kCorrupt, path + ": context out_audio has unexpected sizes");
    w->history = history;
    // The past taps' parts on the code embeddings as tables (context_heads.h), when they take
    // at most 32 MB (H=16, C=128: 8 MB, and 4 MB fewer weights read per frame; H=64 would
    // need 134 MB and keeps the products).
    const int64_t table_bytes = l * h * c * hd;
    w->use_tables = table_bytes <= (int64_t{32} << 20);
    if (w->use_tables)
      for (ContextWeights::Tap& tap : w->taps) {
        const int first_col = tap.first ? 0 : hd;
        if (!tap.first) tap.past_x = tap.past.columns(0, hd, true);
        tap.table = embedding_table(tap.past, first_col, w->embedding, w->heads, w->classes,
                                    w->hidden);
      }
    const int64_t state = ctx.hasattr("state_size") ? ctx.attr("state_size").toInt() : -1;
    if (state != l * history * hd)
      return Error(Errc::kCorrupt, path + ": the context state has " +
                                            std::to_string(state) + " values, not layers × " +
                                            "largest dilation × H·D = " +
                                            std::to_string(l * history * hd));
    // Float copies from older exports are not needed: drop them (TorchScript's context_step
    // falls back to its per-head Linears when they are empty).
    for (const char* a : {"step_cur_w", "step_cur_b", "step_out_w", "step_out_b"})
      ctx.setattr(a, torch::zeros({0}));
    impl.native_tensors = {emb};
    return std::shared_ptr<const ContextWeights>(std::move(w));
  } catch (const std::exception& e) {
    return Error(Errc::kCorrupt,
                      path + ": cannot read the context model's step weights: " + torch_message(e));
  }
}

// Calls a TorchBind object's method (the LSTM's CellParamsBase, the packed Linear weights
// inside it): they are not modules, so run_method does not reach them.
c10::IValue call_object(const c10::IValue& object, const char* name) {
  torch::jit::Function& f = object.toObject()->type()->getMethod(name);
  torch::jit::Stack stack{object};
  f.run(stack);
  return stack.front();
}

// A TorchBind LinearPackedParamsBase's weight and bias as an Int8Matrix (what int8_linear does
// for a Linear module).
Int8Matrix int8_packed(const c10::IValue& packed, const torch::Tensor& bias,
                       const std::string& what) {
  auto wb = call_object(packed, "unpack").toTuple();
  const torch::Tensor qw = wb->elements()[0].toTensor();
  if (qw.scalar_type() != torch::kQInt8 || qw.qscheme() != at::kPerTensorAffine ||
      qw.q_zero_point() != 0 || qw.dim() != 2)
    throw std::runtime_error(what + ": not a per-tensor symmetric qint8 weight");
  return qint8_matrix(qw, bias);
}

std::vector<float> float_values(const c10::IValue& v) {
  torch::Tensor t = v.toTensor().to(torch::kFloat32).contiguous();
  return std::vector<float>(t.data_ptr<float>(), t.data_ptr<float>() + t.numel());
}

// The native decoder step's weights (native_decoder.h), int8 MeshTalk files: the decoder's
// qint8 Linears and LSTM and the model's normalisation buffers. The last layer's packed
// weights in the module (its qint8 copy and oneDNN's packed one, 20 MB for 6,706 vertices)
// are then replaced by a 1 × 1 placeholder: from here on the decoder runs natively only.
Expected<std::shared_ptr<const DecoderWeights>> native_decoder_weights(Model::Impl& impl,
                                                                       const ModelMeta& meta) {
  const std::string& path = impl.path;
  try {
    torch::jit::Module dec = impl.module.attr("decoder").toModule();
    for (const char* a : {"displacement", "lstm_residual", "slope", "sizes", "bias", "bottleneck",
                          "lstm", "up"})
      if (!dec.hasattr(a))
        return Error(Errc::kCorrupt, path + ": the decoder lacks " + std::string(a));
    if (!dec.attr("displacement").toBool())
      return Error(Errc::kCorrupt, path + ": the decoder does not output displacements");
    auto w = std::make_shared<DecoderWeights>();
    w->heads = meta.heads;
    w->classes = meta.classes;
    w->v3 = meta.vertex_count * 3;
    w->slope = static_cast<float>(dec.attr("slope").toDouble());
    w->lstm_residual = dec.attr("lstm_residual").toBool();
    for (const c10::IValue& v : dec.attr("sizes").toListRef())
      w->sizes.push_back(static_cast<int>(v.toInt()));
    w->bottleneck = int8_linear(dec.attr("bottleneck").toModule(), "decoder bottleneck");
    const int n = w->bottleneck.rows;
    if (w->sizes.size() < 2 || w->sizes.front() != w->v3 || w->sizes.back() != n ||
        w->bottleneck.cols != meta.heads * meta.classes + n)
      return Error(Errc::kCorrupt, path + ": the decoder's template code layout does not "
                                               "match its bottleneck and the meta's sizes");
    // The quantized LSTM: one CellParamsBase per layer, whose state is ("quantized_dynamic",
    // [b_ih, b_hh], [], [...], [packed w_ih, packed w_hh]).
    torch::jit::Module all = dec.attr("lstm").toModule().attr("_all_weight_values").toModule();
    for (int l = 0; all.hasattr(std::to_string(l)); ++l) {
      const std::string what = "decoder LSTM layer " + std::to_string(l);
      const c10::IValue param = all.attr(std::to_string(l)).toModule().attr("param");
      // A std::vector copy: indexing c10's small inline tuple storage past 3 elements trips
      // GCC's -Warray-bounds.
      const std::vector<c10::IValue> inner =
          call_object(param, "__getstate__").toTupleRef().elements().vec();
      if (inner.size() != 5 || inner[0].toStringRef() != "quantized_dynamic")
        return Error(Errc::kCorrupt, path + ": " + what + " is not dynamically quantized");
      const auto biases = inner[1].toTensorVector();
      const auto packed = inner[4].toListRef();
      if (biases.size() != 2 || packed.size() != 2)
        return Error(Errc::kCorrupt, path + ": " + what + " has unexpected parameters");
      const torch::Tensor b = (biases[0] + biases[1]).to(torch::kFloat32).contiguous();
      DecoderWeights::Lstm cell;
      cell.ih = int8_packed(packed[0], b, what + " w_ih");
      cell.hh = int8_packed(packed[1], torch::Tensor(), what + " w_hh");
      if (cell.ih.rows != 4 * n || cell.ih.cols != n || cell.hh.rows != 4 * n || cell.hh.cols != n)
        return Error(Errc::kCorrupt, path + ": " + what + " has unexpected sizes");
      w->lstm.push_back(std::move(cell));
    }
    if (w->lstm.empty()) return Error(Errc::kCorrupt, path + ": the decoder has no LSTM");
    torch::jit::Module up = dec.attr("up").toModule();
    int in = n;
    for (int i = 0; up.hasattr(std::to_string(i)); ++i) {
      w->up.push_back(int8_linear(up.attr(std::to_string(i)).toModule(),
                                  "decoder up layer " + std::to_string(i)));
      if (w->up.back().cols != in)
        return Error(Errc::kCorrupt, path + ": decoder up layer " + std::to_string(i) +
                                              " has unexpected sizes");
      in = w->up.back().rows;
    }
    // Each up layer but the last adds an encoder activation of its width, in reverse order.
    const size_t ups = w->up.size();
    bool skips_fit = ups + 1 == w->sizes.size() && in == w->v3;
    for (size_t i = 0; skips_fit && i + 1 < ups; ++i)
      skips_fit = w->up[i].rows == w->sizes[w->sizes.size() - 2 - i];
    if (!skips_fit)
      return Error(Errc::kCorrupt, path + ": the decoder's up layers do not mirror its "
                                               "template encoder");
    w->bias = float_values(dec.attr("bias"));
    w->expr_mean = float_values(impl.module.attr("expr_mean"));
    w->expr_std = float_values(impl.module.attr("expr_std"));
    w->vertex_mean = float_values(impl.module.attr("vertex_mean"));
    w->vertex_std = float_values(impl.module.attr("vertex_std"));
    for (const auto* v : {&w->bias, &w->expr_mean, &w->expr_std, &w->vertex_mean, &w->vertex_std})
      if (v->size() != static_cast<size_t>(w->v3))
        return Error(Errc::kCorrupt, path + ": the decoder's normalisation has " +
                                              std::to_string(v->size()) + " values, not V*3");
    // Drop the module's copies of the last layer (TorchScript's decode paths are unusable from
    // here on; Model::Impl loses them).
    torch::jit::Module last_packed =
        up.attr(std::to_string(ups - 1)).toModule().attr("_packed_params").toModule();
    last_packed.run_method("set_weight_bias",
                           at::quantize_per_tensor(torch::zeros({1, 1}), 1.0, 0, torch::kQInt8),
                           c10::IValue());
    return std::shared_ptr<const DecoderWeights>(std::move(w));
  } catch (const std::exception& e) {
    return Error(Errc::kCorrupt,
                      path + ": cannot read the decoder's int8 weights: " + torch_message(e));
  }
}

// The native audio step's weights (native_audio.h), files whose audio encoder is quantized:
// its TemporalConvs' and output layer's qint8 Linears and the mel normalisation. nullptr when
// the audio encoder was left float (export --float-parts audio): TorchScript runs it.
Expected<std::shared_ptr<const AudioWeights>> native_audio_weights(Model::Impl& impl,
                                                                   const ModelMeta& meta) {
  const std::string& path = impl.path;
  try {
    if (!impl.module.hasattr("audio"))
      return Error(Errc::kCorrupt, path + ": the model has no audio encoder");
    torch::jit::Module enc = impl.module.attr("audio").toModule();
    for (const char* a : {"first", "convs", "out", "slope", "n_mels", "channels", "pool",
                          "window", "state_sizes", "mel_mean", "mel_std"})
      if (!enc.hasattr(a))
        return Error(Errc::kCorrupt, path + ": the audio encoder lacks " + std::string(a));
    if (!enc.attr("out").toModule().hasattr("_packed_params"))
      return std::shared_ptr<const AudioWeights>{};  // float audio encoder
    auto w = std::make_shared<AudioWeights>();
    w->n_mels = static_cast<int>(enc.attr("n_mels").toInt());
    w->channels = static_cast<int>(enc.attr("channels").toInt());
    w->pool = static_cast<int>(enc.attr("pool").toInt());
    w->window = static_cast<int>(enc.attr("window").toInt());
    w->slope = static_cast<float>(enc.attr("slope").toDouble());
    const auto conv = [&](const torch::jit::Module& m, const std::string& what) {
      AudioWeights::Conv c;
      c.cin = static_cast<int>(m.attr("cin").toInt());
      c.taps = static_cast<int>(m.attr("taps").toInt());
      c.dilation = static_cast<int>(m.attr("dilation").toInt());
      c.lin = int8_linear(m.attr("lin").toModule(), what);
      if (c.taps < 1 || c.dilation < 1 || c.lin.cols != c.taps * c.cin ||
          c.lin.rows != w->channels)
        throw std::runtime_error(what + " has unexpected sizes");
      return c;
    };
    w->first = conv(enc.attr("first").toModule(), "audio encoder first layer");
    torch::jit::Module convs = enc.attr("convs").toModule();
    for (int i = 0; convs.hasattr(std::to_string(i)); ++i)
      w->convs.push_back(conv(convs.attr(std::to_string(i)).toModule(),
                              "audio encoder layer " + std::to_string(i)));
    w->out = int8_linear(enc.attr("out").toModule(), "audio encoder output layer");
    w->mel_mean = float_values(enc.attr("mel_mean"));
    w->mel_std = float_values(enc.attr("mel_std"));
    std::vector<int> sizes;
    for (const c10::IValue& v : enc.attr("state_sizes").toListRef())
      sizes.push_back(static_cast<int>(v.toInt()));
    if (w->first.cin != w->n_mels || w->n_mels != meta.mel.n_mels || w->pool < 1 ||
        w->out.cols != w->channels || w->out.rows != meta.code_size ||
        w->mel_mean.size() != static_cast<size_t>(w->n_mels) ||
        w->mel_std.size() != static_cast<size_t>(w->n_mels) || sizes != w->state_sizes())
      return Error(Errc::kCorrupt, path + ": the audio encoder's sizes or state layout "
                                               "do not match its layers");
    return std::shared_ptr<const AudioWeights>(std::move(w));
  } catch (const std::exception& e) {
    return Error(Errc::kCorrupt,
                      path + ": cannot read the audio encoder's int8 weights: " + torch_message(e));
  }
}

}  // namespace

std::string torch_message(const std::exception& e) {
  std::string m;
  if (const auto* ce = dynamic_cast<const c10::Error*>(&e))
    m = ce->what_without_backtrace();
  else
    m = e.what();
  // TorchScript errors carry the scripted source after the first lines: keep it short.
  std::string out;
  int lines = 0;
  for (size_t i = 0; i < m.size() && lines < 3; ++i) {
    if (m[i] == '\n') {
      ++lines;
      if (!out.empty() && out.back() != ' ') out += ' ';
      continue;
    }
    out += m[i];
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

Expected<c10::IValue> Model::Impl::call(const std::optional<torch::jit::Method>& method,
                                        const char* name, std::vector<c10::IValue> args) const {
  if (!method) return Error(Errc::kNotSupported, path + ": the model has no method " + name);
  try {
    c10::InferenceMode guard;
    return (*method)(std::move(args));
  } catch (const std::exception& e) {
    return Error(Errc::kInternal, path + ": " + name + ": " + torch_message(e));
  }
}

std::vector<std::string> quantized_engines() {
  std::vector<std::string> out;
  for (at::QEngine e : at::globalContext().supportedQEngines())
    if (e != at::QEngine::NoQEngine) out.push_back(lower(c10::toString(e)));
  return out;
}

Model::~Model() = default;

Expected<std::shared_ptr<const Model>> Model::load(const std::string& path,
                                                   const LoadOptions& options) {
  MT_RETURN_IF_ERROR(check_regular_file(path, "model file"));
  auto text = read_meta(path);
  if (!text) return text.error();
  auto meta = parse_model_meta(*text, path);
  if (!meta) return meta.error();

  std::string engine;
  if (meta->quantized) {
    const std::vector<std::string> available = quantized_engines();
    std::string joined;
    for (const auto& e : available) joined += (joined.empty() ? "" : ", ") + e;
    engine = options.engine.empty() ? choose_engine(available) : options.engine;
    if (engine.empty() || !qengine_of(engine)) {
      const std::string why = options.engine.empty() ? "this libtorch has no quantized engine"
                                                     : "quantized engine " + options.engine +
                                                           " is not in this libtorch";
      if (!options.float_fallback.empty()) {
        MT_LOG(kWarn) << path << ": " << why << " (has: " << (joined.empty() ? "none" : joined)
                      << "); loading the float model " << options.float_fallback;
        LoadOptions fallback = options;
        fallback.float_fallback.clear();
        auto m = load(options.float_fallback, fallback);
        if (!m) return m.error();
        if ((*m)->meta().quantized)
          return Error(Errc::kInvalidArgument,
                            options.float_fallback + ": the float fallback is quantized too");
        const_cast<Model&>(**m).fell_back_ = true;
        return m;
      }
      return Error(Errc::kNotSupported,
                        path + ": an int8 model, but " + why +
                            " (has: " + (joined.empty() ? "none" : joined) +
                            "); use the float model or a libtorch built with onednn");
    }
    if (engine != meta->engine)
      MT_LOG(kInfo) << path << ": packed for " << meta->engine << ", running on " << engine;
    at::globalContext().setQEngine(*qengine_of(engine));
  }
  if (options.threads > 0) {
    at::set_num_threads(options.threads);
    set_blas_threads(options.threads);
  }

  auto impl = std::make_unique<Impl>();
  impl->path = path;
  try {
    impl->module = torch::jit::load(path, torch::kCPU);
    impl->module.eval();
  } catch (const std::exception& e) {
    return Error(Errc::kCorrupt, path + ": libtorch cannot load it: " + torch_message(e));
  }
  auto find = [&](const char* name, std::optional<torch::jit::Method>* dst) {
    if (auto m = impl->module.find_method(name)) *dst = *m;
  };
  find("audio_initial_state", &impl->audio_initial_state);
  find("audio_push", &impl->audio_push);
  find("context_initial_state", &impl->context_initial_state);
  find("context_step", &impl->context_step);
  find("encode_template", &impl->encode_template);
  find("decoder_initial_state", &impl->decoder_initial_state);
  find("decode_step", &impl->decode_step);
  find("audio_codes", &impl->audio_codes);
  find("sample", &impl->sample);
  find("context_logits", &impl->context_logits);
  find("encode", &impl->encode);
  find("decode", &impl->decode);
  find("animate", &impl->animate);
  find("audio_window_code", &impl->audio_window_code);
  find("context_bases", &impl->context_bases);
  std::vector<const char*> missing;
  auto need = [&](const std::optional<torch::jit::Method>& m, const char* name) {
    if (!m) missing.push_back(name);
  };
  need(impl->audio_initial_state, "audio_initial_state");
  need(impl->audio_push, "audio_push");
  need(impl->encode_template, "encode_template");
  need(impl->decoder_initial_state, "decoder_initial_state");
  need(impl->decode_step, "decode_step");
  need(impl->animate, "animate");
  if (meta->kind == ModelKind::kMeshTalk) {
    need(impl->context_initial_state, "context_initial_state");
    need(impl->context_step, "context_step");
    need(impl->audio_codes, "audio_codes");
    need(impl->sample, "sample");
    need(impl->context_logits, "context_logits");
    need(impl->encode, "encode");
    need(impl->decode, "decode");
  }
  if (!missing.empty()) {
    std::string list;
    for (const char* m : missing) list += (list.empty() ? "" : ", ") + std::string(m);
    return Error(Errc::kCorrupt, path + ": the model lacks the exported method(s) " + list);
  }

  if (meta->kind == ModelKind::kMeshTalk && options.native_context && impl->context_bases) {
    auto native = native_context_weights(*impl, *meta);
    if (!native) return native.error();
    impl->native_context = *native;
  }
  if (meta->quantized && options.native_audio) {
    auto native = native_audio_weights(*impl, *meta);
    if (!native) return native.error();
    impl->native_audio = *native;
  }
  if (meta->kind == ModelKind::kMeshTalk && meta->quantized && options.native_decoder) {
    auto native = native_decoder_weights(*impl, *meta);
    if (!native) return native.error();
    impl->native_decoder = *native;
    // The module's last decoder layer is a placeholder now (native_decoder_weights).
    impl->decode_step.reset();
    impl->decode.reset();
    impl->animate.reset();
  }

  std::shared_ptr<Model> model(new Model());
  model->path_ = path;
  model->meta_ = std::move(*meta);
  model->engine_ = engine;
  model->impl_ = std::move(impl);
  return std::shared_ptr<const Model>(std::move(model));
}

bool Model::native_context() const { return impl_->native_context != nullptr; }
bool Model::native_decoder() const { return impl_->native_decoder != nullptr; }
bool Model::native_audio() const { return impl_->native_audio != nullptr; }

Status Model::check_template(std::span<const float> positions, std::span<const uint32_t> triangles,
                             const std::string& origin) const {
  const size_t v = positions.size() / 3;
  if (positions.size() % 3 != 0 || v != meta_.vertex_count)
    return Error(Errc::kInvalidArgument,
                      origin + ": " + std::to_string(v) + " vertices, but the model " + path_ +
                          " animates a face of " + std::to_string(meta_.vertex_count));
  const std::string sha = topology_sha256(triangles);
  if (sha != meta_.triangles_sha256)
    return Error(Errc::kInvalidArgument, origin + ": another topology than the model's (" +
                                                  std::to_string(triangles.size() / 3) +
                                                  " triangles, sha256 " + sha.substr(0, 12) +
                                                  "..., the model has " +
                                                  std::to_string(meta_.triangle_count) + ", " +
                                                  meta_.triangles_sha256.substr(0, 12) + "...)");
  return Status::Ok();
}

// ---------------------------------------------------------------- whole-sequence path

namespace {

Status check_size(const std::string& path, const char* what, size_t got, size_t want) {
  if (got == want) return Status::Ok();
  return Error(Errc::kInvalidArgument, path + ": " + what + " has " + std::to_string(got) +
                                                " values, expected " + std::to_string(want));
}

}  // namespace

Expected<std::vector<float>> Model::audio_codes(const MelFrames& mel, int64_t frames) const {
  if (mel.n_mels != meta_.mel.n_mels && !mel.data.empty())
    return Error(Errc::kInvalidArgument, path_ + ": mel has " + std::to_string(mel.n_mels) +
                                                  " bands, the model " +
                                                  std::to_string(meta_.mel.n_mels));
  if (frames <= 0) return std::vector<float>{};
  const int64_t m = mel.n_frames();
  torch::Tensor t =
      m > 0 ? float_view(mel.data, {m, meta_.mel.n_mels}) : torch::zeros({0, meta_.mel.n_mels});
  auto r = impl_->call(impl_->audio_codes, "audio_codes", {t, frames});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

NativeContextScratch::NativeContextScratch(const ContextWeights& w)
    : bases(static_cast<size_t>(w.layers) * w.heads * w.hidden),
      oa(static_cast<size_t>(w.heads) * w.classes),
      logits(static_cast<size_t>(w.heads) * w.classes),
      now(static_cast<size_t>(w.layers) * w.heads * w.hidden) {}

Status native_context_step(const Model::Impl& impl, ContextHeads& heads,
                           NativeContextScratch& scratch, const torch::Tensor& audio_code,
                           torch::Tensor& history, std::span<const float> gumbel,
                           std::span<int64_t> codes) {
  const ContextWeights& w = heads.weights();
  float* hist = history.data_ptr<float>();
  const size_t row = static_cast<size_t>(w.heads) * w.hidden;
  const size_t layers = static_cast<size_t>(w.layers);
  const size_t frames = static_cast<size_t>(history.numel()) / (row * layers);
  if (w.native_bases()) {
    const torch::Tensor code = audio_code.to(torch::kFloat32).contiguous();
    heads.bases({code.data_ptr<float>(), static_cast<size_t>(code.numel())},
                {hist, static_cast<size_t>(history.numel())}, scratch.bases, scratch.oa);
  } else {
    auto b = impl.call(impl.context_bases, "context_bases", {audio_code, history});
    if (!b) return b.error();
    const auto& bo = b->toTupleRef().elements();
    const torch::Tensor bases = bo[0].toTensor().contiguous();
    const torch::Tensor oa = bo[1].toTensor().contiguous();
    std::memcpy(scratch.bases.data(), bases.data_ptr<float>(),
                sizeof(float) * scratch.bases.size());
    std::memcpy(scratch.oa.data(), oa.data_ptr<float>(), sizeof(float) * scratch.oa.size());
  }
  heads.step(scratch.bases, scratch.oa, gumbel, codes, scratch.logits, scratch.now);
  // The history [layers, frames, H*D]: drop each layer's oldest frame, append this one.
  for (size_t l = 0; l < layers; ++l) {
    float* layer = hist + l * frames * row;
    std::memmove(layer, layer + row, sizeof(float) * row * (frames - 1));
    std::memcpy(layer + row * (frames - 1), scratch.now.data() + l * row, sizeof(float) * row);
  }
  return Status::Ok();
}

Expected<std::vector<int64_t>> Model::sample(std::span<const float> codes,
                                             std::span<const float> gumbel) const {
  const int64_t a = meta_.code_size, h = meta_.heads, c = meta_.classes;
  const int64_t t = static_cast<int64_t>(codes.size()) / a;
  MT_RETURN_IF_ERROR(check_size(path_, "audio codes", codes.size(), static_cast<size_t>(t * a)));
  MT_RETURN_IF_ERROR(check_size(path_, "gumbel", gumbel.size(), static_cast<size_t>(t * h * c)));
  if (t == 0) return std::vector<int64_t>{};
  if (impl_->native_context) {  // the Animator's step, frame after frame
    auto state = impl_->call(impl_->context_initial_state, "context_initial_state", {});
    if (!state) return state.error();
    torch::Tensor history = state->toTensor().to(torch::kFloat32).contiguous().clone();
    ContextHeads heads(impl_->native_context);
    NativeContextScratch scratch(*impl_->native_context);
    std::vector<int64_t> out(static_cast<size_t>(t * h));
    try {
      for (int64_t i = 0; i < t; ++i) {
        const torch::Tensor code =
            float_view(codes.subspan(static_cast<size_t>(i * a), static_cast<size_t>(a)), {a});
        MT_RETURN_IF_ERROR(native_context_step(
            *impl_, heads, scratch, code, history,
            gumbel.subspan(static_cast<size_t>(i * h * c), static_cast<size_t>(h * c)),
            std::span<int64_t>(out).subspan(static_cast<size_t>(i * h), static_cast<size_t>(h))));
      }
    } catch (const std::exception& e) {
      return Error(Errc::kInternal, path_ + ": sample: " + torch_message(e));
    }
    return out;
  }
  auto r = impl_->call(impl_->sample, "sample",
                       {float_view(codes, {t, a}), float_view(gumbel, {t, h, c})});
  if (!r) return r.error();
  return to_vector<int64_t>(r->toTensor());
}

Expected<std::vector<float>> Model::context_logits(std::span<const int64_t> codes,
                                                   std::span<const float> audio) const {
  const int64_t a = meta_.code_size, h = meta_.heads;
  const int64_t t = static_cast<int64_t>(codes.size()) / h;
  MT_RETURN_IF_ERROR(check_size(path_, "audio codes", audio.size(), static_cast<size_t>(t * a)));
  if (t == 0) return std::vector<float>{};
  auto r = impl_->call(impl_->context_logits, "context_logits",
                       {long_view(codes, {t, h}), float_view(audio, {t, a})});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

Expected<std::vector<int64_t>> Model::encode(std::span<const float> meshes,
                                             std::span<const float> audio,
                                             std::span<const float> templ) const {
  const int64_t v = meta_.vertex_count, a = meta_.code_size;
  const int64_t t = static_cast<int64_t>(meshes.size()) / (v * 3);
  MT_RETURN_IF_ERROR(check_size(path_, "meshes", meshes.size(), static_cast<size_t>(t * v * 3)));
  MT_RETURN_IF_ERROR(check_size(path_, "audio codes", audio.size(), static_cast<size_t>(t * a)));
  MT_RETURN_IF_ERROR(check_size(path_, "template", templ.size(), static_cast<size_t>(v * 3)));
  if (t == 0) return std::vector<int64_t>{};
  auto r = impl_->call(
      impl_->encode, "encode",
      {float_view(meshes, {t, v, 3}), float_view(audio, {t, a}), float_view(templ, {v, 3})});
  if (!r) return r.error();
  return to_vector<int64_t>(r->toTensor());
}

Expected<std::vector<float>> Model::decode(std::span<const int64_t> codes,
                                           std::span<const float> templ) const {
  const int64_t v = meta_.vertex_count, h = meta_.heads;
  const int64_t t = static_cast<int64_t>(codes.size()) / h;
  MT_RETURN_IF_ERROR(check_size(path_, "codes", codes.size(), static_cast<size_t>(t * h)));
  MT_RETURN_IF_ERROR(check_size(path_, "template", templ.size(), static_cast<size_t>(v * 3)));
  if (t == 0) return std::vector<float>{};
  if (impl_->native_decoder) {  // the Animator's step, frame after frame
    for (int64_t code : codes)
      if (code < 0 || code >= meta_.classes)
        return Error(Errc::kInvalidArgument, path_ + ": decode: code " +
                                                      std::to_string(code) + " is not below " +
                                                      std::to_string(meta_.classes));
    auto tcode = impl_->call(impl_->encode_template, "encode_template",
                             {float_view(templ, {v, 3}).clone()});
    if (!tcode) return tcode.error();
    NativeDecoder dec(impl_->native_decoder);
    if (!dec.set_template(to_vector<float>(tcode->toTensor())))
      return Error(Errc::kCorrupt, path_ + ": encode_template gave a code of another size "
                                                "than the decoder's layout");
    std::vector<float> out(static_cast<size_t>(t * v * 3));
    for (int64_t i = 0; i < t; ++i)
      dec.step(codes.subspan(static_cast<size_t>(i * h), static_cast<size_t>(h)),
               std::span<float>(out).subspan(static_cast<size_t>(i * v * 3),
                                             static_cast<size_t>(v * 3)));
    return out;
  }
  auto r =
      impl_->call(impl_->decode, "decode", {long_view(codes, {t, h}), float_view(templ, {v, 3})});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

Expected<std::vector<float>> Model::audio_window_code(std::span<const float> window) const {
  const int64_t w = meta_.window_frames, n = meta_.mel.n_mels;
  MT_RETURN_IF_ERROR(check_size(path_, "mel window", window.size(), static_cast<size_t>(w * n)));
  auto r = impl_->call(impl_->audio_window_code, "audio_window_code", {float_view(window, {w, n})});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

Expected<std::vector<float>> Model::baseline_animate(const MelFrames& mel,
                                                     std::span<const float> templ,
                                                     int64_t frames) const {
  if (meta_.kind != ModelKind::kRegressionBaseline)
    return Error(Errc::kInvalidArgument, path_ + ": not a regression baseline");
  const int64_t v = meta_.vertex_count;
  MT_RETURN_IF_ERROR(check_size(path_, "template", templ.size(), static_cast<size_t>(v * 3)));
  if (frames <= 0) return std::vector<float>{};
  const int64_t m = mel.n_frames();
  torch::Tensor t =
      m > 0 ? float_view(mel.data, {m, meta_.mel.n_mels}) : torch::zeros({0, meta_.mel.n_mels});
  auto r = impl_->call(impl_->animate, "animate", {t, float_view(templ, {v, 3}), frames});
  if (!r) return r.error();
  return to_vector<float>(r->toTensor());
}

}  // namespace mt::inference
