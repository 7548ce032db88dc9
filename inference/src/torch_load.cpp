// TorchScript files' loader (libtorch; backend.h): meta.json from the archive, the quantized
// engine, the module and its methods, and the choice of each per-frame step's implementation.
// See torch_module.h.
#include <ATen/Context.h>
#include <ATen/Parallel.h>
#include <caffe2/serialize/inline_container.h>
#include <dlfcn.h>

#include <algorithm>
#include <cctype>
#include <cstring>

#include "mt/core/log.h"
#include "mt/core/posix.h"
#include "mt/inference/torchscript.h"
#include "torch_module.h"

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

Expected<c10::IValue> TorchModule::call(const std::optional<torch::jit::Method>& method,
                                        const char* name, std::vector<c10::IValue> args) const {
  if (!method) return Error(Errc::kNotSupported, path + ": the model has no method " + name);
  try {
    c10::InferenceMode guard;
    return (*method)(std::move(args));
  } catch (const std::exception& e) {
    return Error(Errc::kInternal, path + ": " + name + ": " + torch_message(e));
  }
}

Expected<torch::Tensor> TorchModule::call_tensor(const std::optional<torch::jit::Method>& method,
                                                 const char* name,
                                                 std::vector<c10::IValue> args) const {
  auto r = call(method, name, std::move(args));
  if (!r) return r.error();
  if (!r->isTensor()) return Error(Errc::kCorrupt, path + ": " + name + " did not return a tensor");
  return r->toTensor();
}

std::vector<std::string> quantized_engines() {
  std::vector<std::string> out;
  for (at::QEngine e : at::globalContext().supportedQEngines())
    if (e != at::QEngine::NoQEngine) out.push_back(lower(c10::toString(e)));
  return out;
}

Expected<LoadedModel> load_torchscript(const std::string& path, const LoadOptions& options) {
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
        MT_RETURN_IF_ERROR(check_regular_file(options.float_fallback, "model file"));
        auto m = load_torchscript(options.float_fallback, fallback);
        if (!m) return m.error();
        if (m->meta.quantized)
          return Error(Errc::kInvalidArgument,
                       options.float_fallback + ": the float fallback is quantized too");
        m->fell_back = true;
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

  auto impl = std::make_unique<TorchModule>();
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
  find("audio_initial_state", &impl->m.audio_initial_state);
  find("audio_push", &impl->m.audio_push);
  find("context_initial_state", &impl->m.context_initial_state);
  find("context_step", &impl->m.context_step);
  find("encode_template", &impl->m.encode_template);
  find("decoder_initial_state", &impl->m.decoder_initial_state);
  find("decode_step", &impl->m.decode_step);
  find("audio_codes", &impl->m.audio_codes);
  find("context_logits", &impl->m.context_logits);
  find("encode", &impl->m.encode);
  find("animate", &impl->m.animate);
  find("audio_window_code", &impl->m.audio_window_code);
  find("context_bases", &impl->m.context_bases);
  std::vector<const char*> missing;
  auto need = [&](const std::optional<torch::jit::Method>& m, const char* name) {
    if (!m) missing.push_back(name);
  };
  need(impl->m.audio_initial_state, "audio_initial_state");
  need(impl->m.audio_push, "audio_push");
  need(impl->m.encode_template, "encode_template");
  need(impl->m.decoder_initial_state, "decoder_initial_state");
  need(impl->m.decode_step, "decode_step");
  if (meta->kind == ModelKind::kRegressionBaseline) need(impl->m.animate, "animate");
  if (meta->kind == ModelKind::kMeshTalk) {
    need(impl->m.context_initial_state, "context_initial_state");
    need(impl->m.context_step, "context_step");
    need(impl->m.audio_codes, "audio_codes");
    need(impl->m.context_logits, "context_logits");
    need(impl->m.encode, "encode");
  }
  if (!missing.empty()) {
    std::string list;
    for (const char* m : missing) list += (list.empty() ? "" : ", ") + std::string(m);
    return Error(Errc::kCorrupt, path + ": the model lacks the exported method(s) " + list);
  }

  // Each step's implementation, chosen here once (torch_steps.cpp makes the one chosen).
  if (meta->kind == ModelKind::kMeshTalk && options.native_context && impl->m.context_bases) {
    auto native = take_context_weights(*impl, *meta);
    if (!native) return native.error();
    impl->context_weights = *native;
  }
  if (meta->quantized && options.native_audio) {
    auto native = take_audio_weights(*impl, *meta);
    if (!native) return native.error();
    impl->audio_weights = *native;
  }
  if (meta->kind == ModelKind::kMeshTalk && meta->quantized && options.native_decoder) {
    auto native = take_decoder_weights(*impl, *meta);
    if (!native) return native.error();
    impl->decoder_weights = *native;
    // The module's last decoder layer is a placeholder now (take_decoder_weights).
    impl->m.decode_step.reset();
  }

  LoadedModel loaded;
  loaded.path = path;
  loaded.meta = std::move(*meta);
  loaded.engine = engine;
  loaded.backend = std::move(impl);
  return loaded;
}

void enable_torchscript() { set_torchscript_loader(&load_torchscript); }

std::string choose_engine(const std::vector<std::string>& available) {
  for (const char* e : {"onednn", "x86", "fbgemm", "qnnpack"})
    if (std::find(available.begin(), available.end(), e) != available.end()) return e;
  return "";
}

}  // namespace mt::inference
