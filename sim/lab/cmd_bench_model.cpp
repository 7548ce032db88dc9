// meshtalk-lab bench --model M: the runtime's speed on one inference thread, side by side with a
// reference that samples the way the original MeshTalk release does.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "args.h"
#include "lab_commands.h"
#include "model_io.h"
#include "mt/core/clock.h"
#include "mt/core/stats.h"
#include "mt/inference/animator.h"
#include "mt/inference/gumbel.h"
#include "mt/inference/int8_kernel.h"
#include "mt/inference/mel.h"
#include "mt/sim/signal.h"
#include "progress.h"

namespace mt::cli {
namespace {

using inference::Animator;
using inference::Model;
using nlohmann::json;

// Resident and peak resident memory of this process, MB (/proc/self/status).
std::pair<double, double> rss_mb() {
  std::ifstream in("/proc/self/status");
  std::string key;
  double rss = 0, hwm = 0;
  while (in >> key) {
    double kb = 0;
    if (key == "VmRSS:" && in >> kb) rss = kb / 1024;
    if (key == "VmHWM:" && in >> kb) hwm = kb / 1024;
    in.ignore(1 << 20, '\n');
  }
  return {rss, hwm};
}

std::vector<float> bench_audio(const std::string& path, double seconds) {
  if (!path.empty()) {
    auto a = read_audio_16k(path);
    if (a) return *a;
    std::cerr << "meshtalk bench: " << a.error().message() << "\n";
    return {};
  }
  auto sig = sim::make_babble(1);
  std::vector<float> out(static_cast<size_t>(seconds * 16000));
  sig->render(out.data(), out.size(), 16000, 1, 0);
  return out;
}

// The streaming runtime on `audio` in 10 ms blocks (the microphone's period). A frame's compute
// is everything pushed since the previous frame (its mel frames, audio encoder steps, context
// step and decode).
Expected<json> bench_stream(std::shared_ptr<const Model> model, std::span<const float> templ,
                            std::span<const float> audio, bool progress_bar) {
  auto a = Animator::create(model, templ, {1, false});
  if (!a) return a.error();
  std::vector<double> frame_ms;
  frame_ms.reserve(audio.size() / 500);
  int64_t since_frame_ns = 0, total_ns = 0;
  bool emitted = false;
  const auto sink = [&](const inference::AnimatedFrame&) { emitted = true; };
  const auto kBlock = static_cast<size_t>(model->meta().mel.hop);  // 10 ms, the mic's period
  const auto rss0 = rss_mb();
  Progress progress("bench " + model->path(), audio.size() / kBlock, progress_bar);
  for (size_t i = 0; i < audio.size(); i += kBlock) {
    const auto block = audio.subspan(i, std::min(kBlock, audio.size() - i));
    const int64_t t0 = monotonic_now_ns();
    MT_RETURN_IF_ERROR((*a)->push(block, 0, sink));
    const int64_t dt = monotonic_now_ns() - t0;
    since_frame_ns += dt;
    total_ns += dt;
    if (emitted) {
      frame_ms.push_back(static_cast<double>(since_frame_ns) / 1e6);
      since_frame_ns = 0;
      emitted = false;
    }
    progress.update(i / kBlock + 1);
  }
  const auto rss1 = rss_mb();
  const double seconds = static_cast<double>(audio.size()) / model->meta().sample_rate;
  const auto& t = (*a)->timings();
  const double frames = static_cast<double>(std::max<int64_t>(t.frames, 1));
  json j = {{"model", model->path()},
            {"quantized", model->meta().quantized},
            {"engine", model->engine()},
            {"int8_kernel", inference::int8_kernel_name(inference::int8_kernel())},
            {"heads", model->meta().heads},
            {"classes", model->meta().classes},
            {"vertices", model->meta().vertex_count},
            {"audio_s", seconds},
            {"frames", t.frames},
            {"rtf", static_cast<double>(total_ns) / 1e9 / seconds},
            {"frame_ms_mean", static_cast<double>(total_ns) / 1e6 / frames},
            {"frame_ms_p50", quantile(frame_ms, 0.5)},
            {"frame_ms_p99", quantile(frame_ms, 0.99)},
            {"frame_ms_max", quantile(frame_ms, 1.0)},
            {"stage_ms_per_frame",
             {{"mel", static_cast<double>(t.mel_ns) / 1e6 / frames},
              {"audio_encoder", static_cast<double>(t.audio_ns) / 1e6 / frames},
              {"context_model", static_cast<double>(t.context_ns) / 1e6 / frames},
              {"decoder", static_cast<double>(t.decode_ns) / 1e6 / frames}}},
            {"rss_mb_start", rss0.first},
            {"rss_mb", rss1.first},
            {"rss_mb_peak", rss1.second}};
  return j;
}

// The original release's way of sampling, with the same model: per frame the audio encoder
// runs on the frame's whole 61-frame mel window from scratch, and each of the H heads is
// sampled by running the context model over the whole history (teacher-forced logits of every
// frame so far); the decoder runs once over the sequence at the end.
Expected<json> bench_reference(const Model& m, std::span<const float> templ,
                               std::span<const float> audio, bool progress_bar) {
  const auto& meta = m.meta();
  auto spec = inference::MelSpectrogram::create(meta.mel);
  if (!spec) return spec.error();
  const int64_t t0 = monotonic_now_ns();
  auto mel = spec->compute(audio);
  if (!mel) return mel.error();
  const int64_t frames = meta.frames_for_samples(static_cast<int64_t>(audio.size()));
  const int n = meta.mel.n_mels, w = meta.window_frames, h = meta.heads, c = meta.classes;
  const int context = w - 1 - meta.lookahead_frames;
  const float silence = static_cast<float>(std::log(meta.mel.log_offset));
  std::vector<float> window(static_cast<size_t>(w) * n);
  std::vector<float> audio_codes, g(static_cast<size_t>(h) * c);
  std::vector<int64_t> codes;
  Progress progress("reference", static_cast<size_t>(frames), progress_bar);
  for (int64_t t = 0; t < frames; ++t) {
    const int64_t first = meta.mel_of_frame(t) - context;
    for (int k = 0; k < w; ++k) {
      const int64_t j = first + k;
      for (int b = 0; b < n; ++b)
        window[static_cast<size_t>(k) * n + b] =
            j >= 0 && j < mel->n_frames() ? mel->frame(j)[static_cast<size_t>(b)] : silence;
    }
    auto code = m.audio_window_code(window);
    if (!code) return code.error();
    audio_codes.insert(audio_codes.end(), code->begin(), code->end());
    codes.resize(codes.size() + static_cast<size_t>(h), 0);
    inference::gumbel_frame(1, t, h, c, g);
    for (int head = 0; head < h; ++head) {
      auto logits = m.context_logits(codes, audio_codes);
      if (!logits) return logits.error();
      const auto l = std::span<const float>(*logits).subspan(
          (static_cast<size_t>(t) * h + head) * c, static_cast<size_t>(c));
      int best = 0;
      for (int k = 1; k < c; ++k)
        if (l[static_cast<size_t>(k)] + g[static_cast<size_t>(head) * c + k] >
            l[static_cast<size_t>(best)] + g[static_cast<size_t>(head) * c + best])
          best = k;
      codes[static_cast<size_t>(t) * h + head] = best;
    }
    progress.update(static_cast<size_t>(t + 1));
  }
  auto meshes = m.decode(codes, templ);
  if (!meshes) return meshes.error();
  const double seconds = static_cast<double>(audio.size()) / m.meta().sample_rate;
  const double total_s = static_cast<double>(monotonic_now_ns() - t0) / 1e9;
  return json{{"audio_s", seconds}, {"frames", frames}, {"rtf", total_s / seconds},
              {"frame_ms_mean", total_s * 1e3 / static_cast<double>(std::max<int64_t>(frames, 1))}};
}

}  // namespace

int cmd_bench_model(std::span<const std::string> argv) {
  std::string model_path, float_path, audio_path, facekit;
  int seconds = 60, reference_seconds = 5, heads = 0;
  bool json_out = false, no_reference = false;
  Args args(
      "meshtalk-lab bench --model M [--float F] [--heads 16|64] [--seconds S] "
      "[--reference-seconds R] [--json]",
      "The streaming runtime on ONE inference thread: real-time factor (compute time /\n"
      "audio time), per-frame compute p50/p99, resident memory, per-stage times; for M\n"
      "and for its float sibling (F, default: M with _int8 removed from its name, when\n"
      "it exists). In the same run, a reference that samples the way the original\n"
      "MeshTalk release does (the audio encoder on each frame's whole window, every head\n"
      "by re-running the context model over the whole history), on the first R seconds:\n"
      "speedup = reference_rtf / rtf. Audio: S seconds of speech-like babble, or --audio.");
  args.option("--model", &model_path, "M", "exported model (.pt), usually the int8 one",
              Args::kRequired)
      .option("--float", &float_path, "F", "its float model (default: see above)")
      .option("--heads", &heads, "H", "check that the model has H heads (16: default; 64: the "
              "paper's; make one with scripts/bench-models.sh)")
      .option("--seconds", &seconds, "S", "audio to stream (default 60)")
      .option("--reference-seconds", &reference_seconds, "R", "audio for the reference (default 5)")
      .flag("--no-reference", &no_reference, "skip the reference")
      .option("--audio", &audio_path, "WAV", "stream this file instead of babble")
      .option("--facekit", &facekit, "DIR", "the face model folder (template)")
      .flag("--json", &json_out, "print one JSON object on stdout");
  if (auto code = args.parse(argv)) return *code;
  const auto fail = [](const std::string& message) {
    std::cerr << "meshtalk bench: " << message << "\n";
    return 1;
  };
  if (seconds < 1 || reference_seconds < 1) return fail("--seconds and --reference-seconds >= 1");
  auto loaded = load_model(model_path, "", facekit, 1);
  if (!loaded) return fail(loaded.error().message());
  const Model& m = *loaded->model;
  if (heads != 0 && heads != m.meta().heads)
    return fail(model_path + " has " + std::to_string(m.meta().heads) + " heads, not " +
                std::to_string(heads) + " (scripts/bench-models.sh makes a " +
                std::to_string(heads) + "-head model)");
  const auto audio = bench_audio(audio_path, seconds);
  if (audio.empty()) return 1;
  const bool bar = !json_out;
  auto main_run = bench_stream(loaded->model, loaded->templ.positions, audio, bar);
  if (!main_run) return fail(main_run.error().message());
  json out = *main_run;
  if (float_path.empty() && m.meta().quantized) {
    const auto pos = model_path.rfind("_int8");
    if (pos != std::string::npos) {
      std::string candidate = model_path;
      candidate.erase(pos, 5);
      if (std::ifstream(candidate).good()) float_path = candidate;
    }
  }
  if (!float_path.empty()) {
    auto f = Model::load(float_path);
    if (!f) return fail(f.error().message());
    auto fr = bench_stream(*f, loaded->templ.positions, audio, bar);
    if (!fr) return fail(fr.error().message());
    out["float"] = *fr;
    out["int8_speedup_over_float"] = (*fr)["rtf"].get<double>() / out["rtf"].get<double>();
  }
  if (!no_reference && m.meta().kind == inference::ModelKind::kMeshTalk) {
    const size_t n = std::min(audio.size(), static_cast<size_t>(reference_seconds) *
                                              static_cast<size_t>(m.meta().sample_rate));
    auto ref = bench_reference(m, loaded->templ.positions, std::span(audio).first(n), bar);
    if (!ref) {
      out["reference"] = nullptr;
      out["reference_error"] = ref.error().message();
    } else {
      out["reference"] = *ref;
      out["reference_rtf"] = (*ref)["rtf"];
      out["speedup"] = (*ref)["rtf"].get<double>() / out["rtf"].get<double>();
    }
  }
  out["threads"] = 1;
  if (json_out) {
    std::cout << out.dump() << "\n";
    return 0;
  }
  std::printf("%s: rtf %.4f, frame p50 %.2f ms, p99 %.2f ms, rss %.0f MB\n", model_path.c_str(),
              out["rtf"].get<double>(), out["frame_ms_p50"].get<double>(),
              out["frame_ms_p99"].get<double>(), out["rss_mb"].get<double>());
  if (out.contains("float"))
    std::printf("%s: rtf %.4f, frame p50 %.2f ms, p99 %.2f ms\n", float_path.c_str(),
                out["float"]["rtf"].get<double>(), out["float"]["frame_ms_p50"].get<double>(),
                out["float"]["frame_ms_p99"].get<double>());
  if (out.contains("speedup"))
    std::printf("reference (original sampling, %d s): rtf %.3f; speedup %.1fx\n", reference_seconds,
                out["reference_rtf"].get<double>(), out["speedup"].get<double>());
  return 0;
}

}  // namespace mt::cli
