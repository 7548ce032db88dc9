// meshtalk-lab visemes: the viseme poses (mt/inference/visemes.h) measured on a dataset split —
// per OVR viseme, the mean ARKit mouth weights of the frames at the middle of the phonemes it
// stands for — and how often the fit meshtalkd runs names the phoneme's viseme, or one that
// looks the same, at those frames (issue 20, docs/avatars.md "Visemes").
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "args.h"
#include "frame_stream.h"
#include "lab_commands.h"
#include "model_io.h"
#include "mt/inference/arkit.h"
#include "mt/inference/visemes.h"
#include "mt/talker/phonemes.h"
#include "progress.h"

namespace mt::cli {
namespace {

using inference::kOvrVisemeNames;
using inference::kVisemeCount;
using inference::kVisemeMouthShapes;
using nlohmann::json;
using Poses = std::array<std::array<float, kVisemeMouthShapes>, kVisemeCount>;

struct Options {
  std::string data, facekit, poses_out;
  uint32_t max_sequences = 0;
  bool measured = false, json = false;
};

int viseme_index(const char* ovr) {
  for (std::size_t k = 0; k < kVisemeCount; ++k)
    if (std::string(kOvrVisemeNames[k]) == ovr) return static_cast<int>(k);
  return -1;
}

struct Frame {
  int viseme;
  std::array<float, kVisemeMouthShapes> mouth;
  std::vector<float> arkit;
};

Expected<json> run(const Options& o) {
  auto split = EvalSplit::open(o.data, o.facekit);
  if (!split) return split.error();
  const std::vector<std::string> face_names = split->face().expression_names();
  auto arkit = inference::ArkitMapping::create(face_names);
  if (!arkit) return arkit.error();
  const std::vector<std::string> arkit_names(inference::kArkitShapeNames.begin(),
                                             inference::kArkitShapeNames.end());
  std::array<std::size_t, kVisemeMouthShapes> mouth_of{};
  for (std::size_t i = 0; i < kVisemeMouthShapes; ++i)
    mouth_of[i] = static_cast<std::size_t>(
        std::find(arkit_names.begin(), arkit_names.end(), inference::kVisemeMouthNames[i]) -
        arkit_names.begin());
  const uint32_t k = static_cast<uint32_t>(face_names.size());
  const std::size_t n =
      o.max_sequences ? std::min<std::size_t>(split->size(), o.max_sequences) : split->size();
  std::vector<Frame> frames;
  Progress progress("visemes", n, !o.json);
  for (std::size_t i = 0; i < n; ++i) {
    if (stop_requested()) return Error(Errc::kEndOfStream, "interrupted");
    const std::string dir = split->sequence_dir(i);
    std::ifstream meta_in(dir + "/meta.json");
    json meta;
    try {
      meta = json::parse(meta_in);
    } catch (const std::exception& e) {
      return Error(Errc::kBadFormat, dir + "/meta.json: " + e.what());
    }
    const auto count = meta.value("frames", 0u);
    std::ifstream w_in(dir + "/weights.f32", std::ios::binary);
    std::vector<float> w(std::size_t{count} * k);
    w_in.read(reinterpret_cast<char*>(w.data()), static_cast<std::streamsize>(w.size() * 4));
    if (!w_in)
      return Error(Errc::kCorrupt, dir + "/weights.f32: fewer than " + std::to_string(count) +
                                       " frames of " + std::to_string(k) + " weights");
    if (!meta.contains("phonemes") || !meta["phonemes"].is_array())
      return Error(Errc::kBadFormat, dir + "/meta.json: no phonemes");
    for (const json& p : meta["phonemes"]) {
      const char* ovr = talker::ovr_viseme(talker::phoneme_info(p.value("symbol", "_")));
      if (ovr == nullptr) continue;
      const double mid = 0.5 * (p.value("start_s", 0.0) + p.value("end_s", 0.0));
      const auto f = static_cast<std::size_t>(std::lround(mid * split->fps()));
      if (f >= count) continue;
      Frame fr;
      fr.viseme = viseme_index(ovr);
      fr.arkit.resize(52);
      arkit->map(std::span<const float>(&w[f * k], k), fr.arkit);
      for (std::size_t m = 0; m < kVisemeMouthShapes; ++m) fr.mouth[m] = fr.arkit[mouth_of[m]];
      frames.push_back(std::move(fr));
    }
    progress.update(i + 1, dir);
  }
  // The measured poses: per viseme, the mean mouth; silence is the rest pose.
  Poses measured{};
  std::array<int64_t, kVisemeCount> counts{};
  for (const Frame& fr : frames) {
    ++counts[static_cast<std::size_t>(fr.viseme)];
    for (std::size_t m = 0; m < kVisemeMouthShapes; ++m)
      measured[static_cast<std::size_t>(fr.viseme)][m] += fr.mouth[m];
  }
  for (std::size_t v = 0; v < kVisemeCount; ++v)
    for (auto& x : measured[v])
      x = v == 0 || counts[v] == 0 ? 0.0f : x / static_cast<float>(counts[v]);
  if (!o.poses_out.empty()) {
    std::ofstream out(o.poses_out);
    out << "// Written by `meshtalk-lab visemes --data SPLIT --poses-out FILE` from " << n
        << " sequences\n"
           "// of "
        << split->root()
        << ": per viseme (kVisemeNames' order), its pose in\n"
           "// kVisemeMouthNames' order. Included by visemes.cpp.\n";
    char buf[32];
    for (std::size_t v = 0; v < kVisemeCount; ++v) {
      out << "    // " << kOvrVisemeNames[v] << (v == 0 ? ": the rest pose" : "") << "\n    {";
      for (std::size_t m = 0; m < kVisemeMouthShapes; ++m) {
        std::snprintf(buf, sizeof buf, "%.4ff", static_cast<double>(measured[v][m]));
        out << (m == 0 ? "" : m % 9 == 0 ? ",\n     " : ", ") << buf;
      }
      out << "},\n";
    }
    if (!out) return Error(Errc::kIo, o.poses_out + ": cannot write");
  }
  // The fit, with the poses meshtalkd has (or the measured ones), at every phoneme's middle.
  auto fit =
      inference::VisemeFit::create(arkit_names, o.measured ? measured : inference::kVisemePoses);
  if (!fit) return fit.error();
  std::array<int64_t, kVisemeCount> top{}, group{};
  std::vector<float> visemes(kVisemeCount);
  json confusion = json::object();
  for (const Frame& fr : frames) {
    fit->fit(fr.arkit, visemes);
    const auto best = static_cast<std::size_t>(std::max_element(visemes.begin(), visemes.end()) -
                                               visemes.begin());
    const auto truth = static_cast<std::size_t>(fr.viseme);
    if (best == truth) ++top[truth];
    if (inference::viseme_look(best) == inference::viseme_look(truth)) ++group[truth];
    json& row = confusion[kOvrVisemeNames[truth]];
    if (!row.is_object()) row = json::object();
    json& cell = row[kOvrVisemeNames[best]];
    cell = cell.is_number() ? cell.get<int64_t>() + 1 : 1;
  }
  json per = json::object();
  int64_t all = 0, all_group = 0;
  for (std::size_t v = 0; v < kVisemeCount; ++v) {
    const double c = counts[v] ? static_cast<double>(counts[v]) : 1.0;
    per[kOvrVisemeNames[v]] = {{"frames", counts[v]},
                               {"top", static_cast<double>(top[v]) / c},
                               {"look_alike", static_cast<double>(group[v]) / c},
                               {"pose", measured[v]}};
    all += top[v];
    all_group += group[v];
  }
  const double total = frames.empty() ? 1.0 : static_cast<double>(frames.size());
  return json{{"ok", true},
              {"data", o.data},
              {"sequences", n},
              {"frames", frames.size()},
              {"poses", o.measured ? "measured" : "built in"},
              {"top", static_cast<double>(all) / total},
              {"look_alike", static_cast<double>(all_group) / total},
              {"visemes", per},
              {"confusion", confusion}};
}

}  // namespace

int cmd_visemes(std::span<const std::string> argv) {
  Options o;
  Args args(
      "meshtalk-lab visemes --data DATASET/SPLIT [--max-sequences N] [--poses-out FILE]\n"
      "                     [--measured] [--json]",
      "Measures the viseme poses on a dataset split's true weights: per OVR viseme, the mean\n"
      "ARKit mouth weights at the middle of the phonemes it stands for (--poses-out writes\n"
      "them as inference/src/viseme_poses.inc). Then fits the visemes meshtalkd publishes\n"
      "(mt/inference/visemes.h, with its built-in poses, or the measured ones with --measured)\n"
      "at those frames and reports how often the strongest is the phoneme's viseme ('top') or\n"
      "one that looks the same from the lips ('look_alike': the tongue's consonants TH DD kk\n"
      "SS nn RR are one look, E and ih one, oh ou and CH one).");
  args.option("--data", &o.data, "DIR", "a dataset split, e.g. DATASET/train", Args::kRequired)
      .option("--max-sequences", &o.max_sequences, "N", "only the first N sequences")
      .option("--poses-out", &o.poses_out, "FILE", "write the measured poses (C++ initialisers)")
      .option("--facekit", &o.facekit, "DIR", "the face model folder")
      .flag("--measured", &o.measured, "fit with the measured poses, not the built-in ones")
      .flag("--json", &o.json, "print the results as JSON on stdout");
  if (auto code = args.parse(argv)) return *code;
  install_stop_signals();
  auto r = run(o);
  if (!r) return fail_command("visemes", r.error(), o.json);
  if (o.json) {
    std::cout << r->dump() << std::endl;
    return 0;
  }
  std::printf(
      "%zu sequences, %zu phoneme middles, %s poses: strongest viseme right %.1f %%, "
      "one that looks the same %.1f %%\n",
      (*r)["sequences"].get<std::size_t>(), (*r)["frames"].get<std::size_t>(),
      (*r)["poses"].get<std::string>().c_str(), 100 * (*r)["top"].get<double>(),
      100 * (*r)["look_alike"].get<double>());
  for (const char* v : kOvrVisemeNames) {
    const json& x = (*r)["visemes"][v];
    std::printf("  %-3s %6lld frames  right %5.1f %%  looks the same %5.1f %%\n", v,
                x["frames"].get<long long>(), 100 * x["top"].get<double>(),
                100 * x["look_alike"].get<double>());
  }
  return 0;
}

}  // namespace mt::cli
