// meshtalk-lab eval / quantcheck: the metrics of training/eval.py computed by the C++ runtime on a
// dataset split, and the int8-versus-float accuracy check.
#include <cmath>
#include <iostream>
#include <map>
#include <nlohmann/json.hpp>

#include "args.h"
#include "frame_stream.h"
#include "lab_commands.h"
#include "model_io.h"
#include "mt/inference/gumbel.h"
#include "mt/inference/mel.h"
#include "mt/inference/metrics.h"
#include "progress.h"

namespace mt::cli {
namespace {

using inference::MetricAccumulator;
using inference::MetricResult;
using inference::Model;
using nlohmann::json;

json to_json(const MetricResult& r) {
  json j = {{"lip_error_mm", r.lip_error_mm}, {"vertex_error_mm", r.vertex_error_mm},
            {"blinks", r.blinks}};
  j["upper_face_std_ratio"] = r.upper_face_std_ratio ? json(*r.upper_face_std_ratio) : json();
  j["blink_rate_ratio"] = r.blink_rate_ratio ? json(*r.blink_rate_ratio) : json();
  return j;
}

std::string opt(const std::optional<double>& v) {
  if (!v) return "n/a";
  char b[32];
  std::snprintf(b, sizeof b, "%.3f", *v);
  return b;
}

// T×H×C noise of the evaluation's seed (training/eval.py: 1000003·(k + 1) + sequence index).
std::vector<float> noise(const Model& m, int64_t frames, uint64_t seed) {
  const int h = m.meta().heads, c = m.meta().classes;
  std::vector<float> g(static_cast<size_t>(frames) * h * c);
  for (int64_t t = 0; t < frames; ++t)
    inference::gumbel_frame(seed, t, h, c, std::span(g).subspan(static_cast<size_t>(t) * h * c));
  return g;
}

// -ln p(code) summed over the T×H codes, from T×H×C logits.
double nll(std::span<const float> logits, std::span<const int64_t> codes, int classes) {
  double s = 0;
  for (size_t i = 0; i < codes.size(); ++i) {
    const auto l = logits.subspan(i * static_cast<size_t>(classes), static_cast<size_t>(classes));
    double mx = l[0];
    for (float x : l) mx = std::max(mx, double{x});
    double z = 0;
    for (float x : l) z += std::exp(double{x} - mx);
    s += mx + std::log(z) - l[static_cast<size_t>(codes[i])];
  }
  return s;
}

struct EvalOptions {
  std::string model, data, baseline, facekit;
  int seeds = 5;
  uint64_t max_sequences = 0;
  bool progress = true;
};

Expected<json> evaluate(const EvalOptions& o) {
  auto model = Model::load(o.model);
  if (!model) return model.error();
  const Model& m = **model;
  if (m.meta().kind != inference::ModelKind::kMeshTalk)
    return Error(Errc::kInvalidArgument, o.model + ": not a MeshTalk model (a baseline? "
                                                        "pass it with --baseline)");
  auto split = EvalSplit::open(o.data, o.facekit);
  if (!split) return split.error();
  if (split->vertex_count() != m.meta().vertex_count)
    return Error(Errc::kInvalidArgument,
                      o.data + ": " + std::to_string(split->vertex_count()) +
                          " vertices, the model " + std::to_string(m.meta().vertex_count));
  MT_RETURN_IF_ERROR(m.check_template(split->face().neutral(), split->face().triangles(),
                                      "the face model of " + o.data));
  std::shared_ptr<const Model> base;
  if (!o.baseline.empty()) {
    auto b = Model::load(o.baseline);
    if (!b) return b.error();
    if ((*b)->meta().kind != inference::ModelKind::kRegressionBaseline)
      return Error(Errc::kInvalidArgument, o.baseline + ": not a regression baseline");
    if ((*b)->meta().vertex_count != m.meta().vertex_count)
      return Error(Errc::kInvalidArgument, o.baseline + ": another vertex count");
    base = *b;
  }
  const auto mk = [&] {
    return MetricAccumulator(split->vertex_count(), split->lip_vertices(), split->upper_face(),
                             split->landmarks());
  };
  MetricAccumulator truth = mk(), argmax = mk(), recon = mk(), reg = mk();
  std::vector<MetricAccumulator> samp;
  for (int k = 0; k < o.seeds; ++k) samp.push_back(mk());
  // The same per speaker's voice and per speech engine (how well the model follows each
  // voice's lips; the recorded speakers of flite and festival against espeak-ng's).
  struct PerVoice {
    MetricAccumulator truth, recon, reg;
    std::vector<MetricAccumulator> samp;
    int64_t sequences = 0;
  };
  std::map<std::string, PerVoice> voices, engines;
  const auto group = [&](std::map<std::string, PerVoice>& groups, const std::string& key) -> PerVoice& {
    auto [it, fresh] = groups.try_emplace(key.empty() ? "?" : key, PerVoice{mk(), mk(), mk(), {}, 0});
    if (fresh)
      for (int k = 0; k < o.seeds; ++k) it->second.samp.push_back(mk());
    return it->second;
  };
  double total_nll = 0;
  int64_t ncodes = 0;
  const size_t n = o.max_sequences ? std::min<size_t>(split->size(), o.max_sequences) : split->size();
  const int h = m.meta().heads, c = m.meta().classes;
  Progress progress("eval", n, o.progress);
  for (size_t i = 0; i < n; ++i) {
    if (stop_requested()) return Error(Errc::kEndOfStream, "interrupted");
    auto item = split->load(i);
    if (!item) return item.error();
    const auto& tm = item->templ;
    const auto& gt = item->truth;
    truth.add(gt, gt, tm);
    PerVoice* const pgs[2] = {&group(voices, item->voice), &group(engines, item->engine)};
    for (PerVoice* pg : pgs) {
      ++pg->sequences;
      pg->truth.add(gt, gt, tm);
    }
    auto a = m.audio_codes(item->audio, item->frames);
    if (!a) return a.error().context(split->sequence_dir(i));
    auto codes = m.encode(gt, *a, tm);
    if (!codes) return codes.error();
    auto logits = m.context_logits(*codes, *a);
    if (!logits) return logits.error();
    total_nll += nll(*logits, *codes, c);
    ncodes += static_cast<int64_t>(codes->size());
    auto rec = m.decode(*codes, tm);
    if (!rec) return rec.error();
    recon.add(*rec, gt, tm);
    for (PerVoice* pg : pgs) pg->recon.add(*rec, gt, tm);
    std::vector<float> zeros(static_cast<size_t>(item->frames) * h * c, 0.0f);
    auto am = m.sample(*a, zeros);
    if (!am) return am.error();
    auto amesh = m.decode(*am, tm);
    if (!amesh) return amesh.error();
    argmax.add(*amesh, gt, tm);
    for (int k = 0; k < o.seeds; ++k) {
      const auto g = noise(m, item->frames, 1000003ull * static_cast<uint64_t>(k + 1) + i);
      auto sc = m.sample(*a, g);
      if (!sc) return sc.error();
      auto sm = m.decode(*sc, tm);
      if (!sm) return sm.error();
      samp[static_cast<size_t>(k)].add(*sm, gt, tm);
      for (PerVoice* pg : pgs) pg->samp[static_cast<size_t>(k)].add(*sm, gt, tm);
    }
    if (base) {
      auto bm = base->baseline_animate(item->audio, tm, item->frames);
      if (!bm) return bm.error();
      reg.add(*bm, gt, tm);
      for (PerVoice* pg : pgs) pg->reg.add(*bm, gt, tm);
    }
    progress.update(i + 1, split->sequence_dir(i));
  }
  std::vector<MetricResult> per_seed;
  json seeds = json::array();
  for (const auto& acc : samp) {
    per_seed.push_back(acc.result(truth));
    seeds.push_back(to_json(per_seed.back()));
  }
  const MetricResult top = inference::mean_results(per_seed);
  json modes;
  modes["sampling"] = to_json(top);
  modes["sampling"]["seeds"] = seeds;
  modes["argmax"] = to_json(argmax.result(truth));
  modes["reconstruction"] = to_json(recon.result(truth));
  if (base) modes["regression_baseline"] = to_json(reg.result(truth));
  json out = to_json(top);
  out.erase("blinks");
  out["perplexity"] = std::exp(total_nll / static_cast<double>(std::max<int64_t>(ncodes, 1)));
  out["modes"] = modes;
  const auto by_group = [&](const std::map<std::string, PerVoice>& groups) {
    json out_groups = json::object();
    for (const auto& [name, pv] : groups) {
      std::vector<MetricResult> vs;
      for (const auto& acc : pv.samp) vs.push_back(acc.result(pv.truth));
      json v = {{"sequences", pv.sequences},
                {"frames", pv.truth.frames()},
                {"lip_error_mm", inference::mean_results(vs).lip_error_mm},
                {"reconstruction_lip_error_mm", pv.recon.result(pv.truth).lip_error_mm}};
      if (base) v["regression_baseline_lip_error_mm"] = pv.reg.result(pv.truth).lip_error_mm;
      out_groups[name] = v;
    }
    return out_groups;
  };
  out["voices"] = by_group(voices);
  out["engines"] = by_group(engines);
  out["sequences"] = n;
  out["frames"] = truth.frames();
  out["truth_blinks"] = truth.blinks();
  out["model"] = o.model;
  out["quantized"] = m.meta().quantized;
  out["engine"] = m.engine().empty() ? json() : json(m.engine());
  out["runtime"] = "c++";
  return out;
}

}  // namespace

int cmd_eval(std::span<const std::string> argv) {
  EvalOptions o;
  bool json_out = false;
  Args args(
      "meshtalk-lab eval --model M --data DATASET/SPLIT [--baseline B] [--seeds N] "
      "[--max-sequences N] [--json]",
      "The metrics of `python -m training.eval`, computed by the C++ runtime on a dataset\n"
      "split: lip error, vertex error, upper-face std ratio, blink rate ratio, for\n"
      "audio-driven sampling (mean over --seeds seeds, the same noise as the Python\n"
      "evaluation), argmax, reconstruction and the regression baseline; the context\n"
      "model's perplexity; and the lip errors per speaker's voice (\"voices\") and per\n"
      "speech engine (\"engines\"). The top-level values are the sampling mode's.");
  args.option("--model", &o.model, "M", "exported MeshTalk model (.pt)", Args::kRequired)
      .option("--data", &o.data, "DIR", "a dataset split, e.g. DATASET/test", Args::kRequired)
      .option("--baseline", &o.baseline, "B", "exported regression baseline (.pt)")
      .option("--seeds", &o.seeds, "N", "sampling seeds (default 5)")
      .option("--max-sequences", &o.max_sequences, "N", "only the first N sequences")
      .option("--facekit", &o.facekit, "DIR", "the face model folder")
      .flag("--json", &json_out, "print the results as JSON on stdout");
  if (auto code = args.parse(argv)) return *code;
  if (o.seeds < 1 || o.seeds > 100) {
    std::cerr << "meshtalk-lab eval: --seeds " << o.seeds << " out of range 1..100\n";
    return kExitUsage;
  }
  install_stop_signals();
  o.progress = !json_out;
  auto res = evaluate(o);
  if (!res) {
    std::cerr << "meshtalk-lab eval: " << res.error().message() << "\n";
    return 1;
  }
  if (json_out) {
    std::cout << res->dump(1) << "\n";
    return 0;
  }
  for (const auto& [mode, r] : (*res)["modes"].items()) {
    std::printf("%-20s lip %.3f mm  vertex %.3f mm  upper std ratio %s  blink ratio %s\n",
                mode.c_str(), r["lip_error_mm"].get<double>(), r["vertex_error_mm"].get<double>(),
                r["upper_face_std_ratio"].is_null()
                    ? "n/a"
                    : opt(r["upper_face_std_ratio"].get<double>()).c_str(),
                r["blink_rate_ratio"].is_null() ? "n/a"
                                                : opt(r["blink_rate_ratio"].get<double>()).c_str());
  }
  std::printf("perplexity %.3f\n", (*res)["perplexity"].get<double>());
  for (const char* what : {"engine", "voice"}) {
    std::printf("lip error per %s (sampling / reconstruction%s):\n", what,
                o.baseline.empty() ? "" : " / regression baseline");
    for (const auto& [name, v] : (*res)[std::string(what) + "s"].items()) {
      std::printf("  %-24s %4d sequences  %.3f / %.3f", name.c_str(), v["sequences"].get<int>(),
                  v["lip_error_mm"].get<double>(), v["reconstruction_lip_error_mm"].get<double>());
      if (v.contains("regression_baseline_lip_error_mm"))
        std::printf(" / %.3f", v["regression_baseline_lip_error_mm"].get<double>());
      std::printf(" mm\n");
    }
  }
  return 0;
}

int cmd_quantcheck(std::span<const std::string> argv) {
  std::string float_path, int8_path, data, facekit;
  uint64_t max_sequences = 0;
  bool json_out = false;
  Args args(
      "meshtalk-lab quantcheck --float F --int8 Q --data DATASET/SPLIT [--max-sequences N] "
      "[--json]",
      "How much int8 quantization changes the output: the float model's sampled codes\n"
      "(seed 1) decoded by both models (mean and max per-vertex distance, and each one's\n"
      "lip error on those codes), and each model's own audio-to-mesh lip error with the\n"
      "same seed.");
  args.option("--float", &float_path, "F", "float model (.pt)", Args::kRequired)
      .option("--int8", &int8_path, "Q", "int8 model of the same training (.pt)", Args::kRequired)
      .option("--data", &data, "DIR", "a dataset split, e.g. DATASET/test", Args::kRequired)
      .option("--max-sequences", &max_sequences, "N", "only the first N sequences")
      .option("--facekit", &facekit, "DIR", "the face model folder")
      .flag("--json", &json_out, "print the results as JSON on stdout");
  if (auto code = args.parse(argv)) return *code;
  const auto fail = [](const std::string& message) {
    std::cerr << "meshtalk-lab quantcheck: " << message << "\n";
    return 1;
  };
  install_stop_signals();
  auto f = Model::load(float_path);
  if (!f) return fail(f.error().message());
  auto q = Model::load(int8_path);
  if (!q) return fail(q.error().message());
  if ((*f)->meta().quantized) return fail(float_path + " is quantized; give the float model");
  if (!(*q)->meta().quantized) return fail(int8_path + " is not quantized");
  if ((*f)->meta().triangles_sha256 != (*q)->meta().triangles_sha256 ||
      (*f)->meta().heads != (*q)->meta().heads || (*f)->meta().classes != (*q)->meta().classes)
    return fail(float_path + " and " + int8_path + " are not the same model (sizes differ)");
  auto split = EvalSplit::open(data, facekit);
  if (!split) return fail(split.error().message());
  const Model& mf = **f;
  const Model& mq = **q;
  const auto mk = [&] {
    return MetricAccumulator(split->vertex_count(), split->lip_vertices(), split->upper_face(),
                             split->landmarks());
  };
  MetricAccumulator truth = mk(), same_f = mk(), same_q = mk(), own_f = mk(), own_q = mk();
  double diff_sum = 0, diff_max = 0;
  int64_t diff_n = 0, codes_equal = 0, codes_total = 0;
  const size_t n = max_sequences ? std::min<size_t>(split->size(), max_sequences) : split->size();
  Progress progress("quantcheck", n, !json_out);
  for (size_t i = 0; i < n; ++i) {
    if (stop_requested()) return fail("interrupted");
    auto item = split->load(i);
    if (!item) return fail(item.error().message());
    const auto& tm = item->templ;
    const auto& gt = item->truth;
    truth.add(gt, gt, tm);
    const auto g = noise(mf, item->frames, 1);
    auto af = mf.audio_codes(item->audio, item->frames);
    auto aq = mq.audio_codes(item->audio, item->frames);
    if (!af || !aq) return fail((!af ? af : aq).error().message());
    auto cf = mf.sample(*af, g);
    auto cq = mq.sample(*aq, g);
    if (!cf || !cq) return fail((!cf ? cf : cq).error().message());
    for (size_t k = 0; k < cf->size(); ++k) codes_equal += (*cf)[k] == (*cq)[k];
    codes_total += static_cast<int64_t>(cf->size());
    auto df = mf.decode(*cf, tm);
    auto dq = mq.decode(*cf, tm);  // the same codes
    auto oq = mq.decode(*cq, tm);  // the int8 model's own codes
    if (!df || !dq || !oq) return fail((!df ? df : !dq ? dq : oq).error().message());
    for (size_t k = 0; k < df->size(); k += 3) {
      const double dx = (*df)[k] - (*dq)[k], dy = (*df)[k + 1] - (*dq)[k + 1],
                   dz = (*df)[k + 2] - (*dq)[k + 2];
      const double d = std::sqrt(dx * dx + dy * dy + dz * dz);
      diff_sum += d;
      diff_max = std::max(diff_max, d);
      ++diff_n;
    }
    same_f.add(*df, gt, tm);
    same_q.add(*dq, gt, tm);
    own_f.add(*df, gt, tm);
    own_q.add(*oq, gt, tm);
    progress.update(i + 1);
  }
  json out = {{"mean_vertex_diff_mm", diff_sum / static_cast<double>(std::max<int64_t>(diff_n, 1))},
              {"max_vertex_diff_mm", diff_max},
              {"lip_error_float_mm", same_f.result(truth).lip_error_mm},
              {"lip_error_int8_mm", same_q.result(truth).lip_error_mm},
              {"lip_error_float_end_to_end_mm", own_f.result(truth).lip_error_mm},
              {"lip_error_int8_end_to_end_mm", own_q.result(truth).lip_error_mm},
              {"codes_equal_fraction",
               static_cast<double>(codes_equal) / static_cast<double>(std::max<int64_t>(codes_total, 1))},
              {"sequences", n},
              {"frames", truth.frames()},
              {"engine", mq.engine()}};
  if (json_out) {
    std::cout << out.dump(1) << "\n";
    return 0;
  }
  std::printf("int8 vs float on the same codes: mean %.4f mm, max %.4f mm per vertex\n",
              out["mean_vertex_diff_mm"].get<double>(), out["max_vertex_diff_mm"].get<double>());
  std::printf("lip error (same codes): float %.3f mm, int8 %.3f mm\n",
              out["lip_error_float_mm"].get<double>(), out["lip_error_int8_mm"].get<double>());
  std::printf("lip error (each end to end, seed 1): float %.3f mm, int8 %.3f mm; %.1f%% of codes "
              "equal\n",
              out["lip_error_float_end_to_end_mm"].get<double>(),
              out["lip_error_int8_end_to_end_mm"].get<double>(),
              100 * out["codes_equal_fraction"].get<double>());
  return 0;
}

}  // namespace mt::cli
