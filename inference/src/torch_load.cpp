// Model::load (libtorch): meta.json from the archive, the quantized engine, the module and its
// methods, and the choice of each per-frame step's implementation. See torch_module.h.
#include <ATen/Context.h>
#include <ATen/Parallel.h>
#include <caffe2/serialize/inline_container.h>
#include <dlfcn.h>

#include <algorithm>
#include <cctype>
#include <cstring>

#include "mt/core/log.h"
#include "mt/core/posix.h"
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
  find("audio_initial_state", &impl->audio_initial_state);
  find("audio_push", &impl->audio_push);
  find("context_initial_state", &impl->context_initial_state);
  find("context_step", &impl->context_step);
  find("encode_template", &impl->encode_template);
  find("decoder_initial_state", &impl->decoder_initial_state);
  find("decode_step", &impl->decode_step);
  find("audio_codes", &impl->audio_codes);
  find("context_logits", &impl->context_logits);
  find("encode", &impl->encode);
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
  if (meta->kind == ModelKind::kRegressionBaseline) need(impl->animate, "animate");
  if (meta->kind == ModelKind::kMeshTalk) {
    need(impl->context_initial_state, "context_initial_state");
    need(impl->context_step, "context_step");
    need(impl->audio_codes, "audio_codes");
    need(impl->context_logits, "context_logits");
    need(impl->encode, "encode");
  }
  if (!missing.empty()) {
    std::string list;
    for (const char* m : missing) list += (list.empty() ? "" : ", ") + std::string(m);
    return Error(Errc::kCorrupt, path + ": the model lacks the exported method(s) " + list);
  }

  // Each step's implementation, chosen here once (torch_steps.cpp makes the one chosen).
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
  }

  auto mel = MelSpectrogram::create(meta->mel);
  if (!mel) return mel.error().context(path);
  std::shared_ptr<Model> model(new Model());
  model->mel_ = std::make_shared<const MelSpectrogram>(std::move(*mel));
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

}  // namespace mt::inference
