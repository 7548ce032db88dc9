// The int8 weights the native steps read (context_heads.h, native_decoder.h, native_audio.h),
// taken from the loaded module's own qint8 tensors, not copied (libtorch). See torch_module.h.
#include <algorithm>
#include <stdexcept>

#include "torch_module.h"

namespace mt::inference {
namespace {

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

}  // namespace

// The native context step's weights (context_heads.h). Float files: the ContextModel's
// pack_step() attributes (stacked per-head weights) and its code embedding (float32: nn.Embedding
// is never quantized); nullptr when the file was exported without pack_step (TorchScript runs
// the step). int8 files: everything from the file's own qint8 Linears (the per-head `cur` and
// `out` ones, the past taps and audio terms), so the export needs no float copies; files that
// still carry the float attributes have them dropped (16 MB at the default size).
Expected<std::shared_ptr<const ContextWeights>> take_context_weights(TorchModule& impl,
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
    prepare_tables(*w);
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

// The native decoder step's weights (native_decoder.h), int8 MeshTalk files: the decoder's
// qint8 Linears and LSTM and the model's normalisation buffers. The last layer's packed
// weights in the module (its qint8 copy and oneDNN's packed one, 20 MB for 6,706 vertices)
// are then replaced by a 1 × 1 placeholder: from here on the decoder runs natively only.
Expected<std::shared_ptr<const DecoderWeights>> take_decoder_weights(TorchModule& impl,
                                                                     const ModelMeta& meta) {
  const std::string& path = impl.path;
  try {
    torch::jit::Module dec = impl.module.attr("decoder").toModule();
    for (const char* a : {"displacement", "lstm_residual", "slope", "sizes", "bias", "bottleneck",
                          "lstm", "up", "enc"})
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
    torch::jit::Module enc = dec.attr("enc").toModule();
    for (int i = 0; enc.hasattr(std::to_string(i)); ++i) {
      w->enc.push_back(int8_linear(enc.attr(std::to_string(i)).toModule(),
                                   "decoder template encoder layer " + std::to_string(i)));
      if (static_cast<size_t>(i) + 1 >= w->sizes.size() || w->enc.back().cols != w->sizes[i] ||
          w->enc.back().rows != w->sizes[i + 1])
        return Error(Errc::kCorrupt, path + ": decoder template encoder layer " +
                                         std::to_string(i) + " has unexpected sizes");
    }
    if (w->enc.size() + 1 != w->sizes.size())
      return Error(Errc::kCorrupt, path + ": the decoder's template encoder has " +
                                       std::to_string(w->enc.size()) + " layers, its code " +
                                       std::to_string(w->sizes.size() - 1));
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
    // here on; TorchModule loses them).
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
Expected<std::shared_ptr<const AudioWeights>> take_audio_weights(TorchModule& impl,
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

}  // namespace mt::inference
