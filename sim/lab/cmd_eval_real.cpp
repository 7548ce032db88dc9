// meshtalk-lab eval-real: a lip check on real recordings (issue 16 §3). Each recording is
// force-aligned to its transcript at the phone level (mt::align, pocketsphinx), animated
// through the streaming runtime the device runs (animate_streaming, as `meshtalk-lab animate`),
// and the lips of the meshes are measured on the aligned phones (mt::metrics, lip_check: the
// definitions are in metrics.h). --synthetic measures dataset sequences the same way (their
// audio aligned with their text), --truth their true meshes instead of the model's.
#include <algorithm>
#include <array>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <nlohmann/json.hpp>
#include <optional>

#include "args.h"
#include "frame_stream.h"
#include "lab_commands.h"
#include "model_io.h"
#include "mouth_plot.h"
#include "mt/align/align.h"
#include "mt/facekit/face_model.h"
#include "mt/inference/metrics.h"
#include "mt/talker/dataset.h"

namespace mt::cli {
namespace {

namespace fs = std::filesystem;
using inference::LipCheck;
using inference::LipShape;
using inference::PhoneSpan;
using nlohmann::json;

int fail(const std::string& message) {
  std::cerr << "meshtalk-lab eval-real: " << message << "\n";
  return 1;
}

// One line of the list: recording<TAB>transcript.
struct ListEntry {
  std::string path;        // as resolved (relative to the list's folder)
  std::string given;       // as written in the list
  std::string transcript;
  std::string where;       // "LIST:N" for messages
};

std::string trim(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  return s.substr(b, s.find_last_not_of(" \t\r\n") - b + 1);
}

Expected<std::vector<ListEntry>> read_list(const std::string& list_path) {
  std::ifstream in(list_path);
  if (!in) return Error(Errc::kNotFound, list_path + ": cannot open the list");
  const fs::path base = fs::path(list_path).parent_path();
  std::vector<ListEntry> out;
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    const std::string where = list_path + ":" + std::to_string(n);
    const std::string t = trim(line);
    if (t.empty() || t[0] == '#') continue;
    const size_t tab = line.find('\t');
    if (tab == std::string::npos)
      return Error(Errc::kInvalidArgument,
                        where + ": expected 'recording<TAB>transcript', found no tab in '" + t + "'");
    ListEntry e;
    e.given = trim(line.substr(0, tab));
    e.transcript = trim(line.substr(tab + 1));
    e.where = where;
    if (e.given.empty()) return Error(Errc::kInvalidArgument, where + ": no recording before the tab");
    if (e.transcript.empty())
      return Error(Errc::kInvalidArgument, where + ": no transcript after the tab");
    const fs::path p(e.given);
    e.path = (p.is_absolute() ? p : base / p).lexically_normal().string();
    if (!fs::is_regular_file(e.path))
      return Error(Errc::kNotFound, where + ": recording " + e.path + " not found");
    out.push_back(std::move(e));
  }
  if (out.empty()) return Error(Errc::kInvalidArgument, list_path + ": lists no recording");
  return out;
}

json opt(const std::optional<double>& v) { return v ? json(*v) : json(); }

json to_json(const LipCheck& r) {
  return {{"frames", r.frames},
          {"phones", r.phones},
          {"bilabials", r.bilabials},
          {"closed", r.closed},
          {"closure_rate", opt(r.closure_rate)},
          {"low_gap_rate", opt(r.low_gap_rate)},
          {"gap_median_mm", opt(r.gap_median_mm)},
          {"open_vowels", r.open_vowels},
          {"open_vowel_mm", opt(r.open_vowel_mm)},
          {"contrast_mm", opt(r.contrast_mm)},
          {"rounded", r.rounded},
          {"spread", r.spread},
          {"rounded_width_mm", opt(r.rounded_width_mm)},
          {"spread_width_mm", opt(r.spread_width_mm)},
          {"rounding_ratio", opt(r.rounding_ratio)},
          {"fv", r.fv},
          {"fv_gap_mm", opt(r.fv_gap_mm)},
          {"fv_open_ratio", opt(r.fv_open_ratio)}};
}

std::string fmt(const std::optional<double>& v, const char* f = "%.2f") {
  if (!v) return "n/a";
  char b[32];
  std::snprintf(b, sizeof b, f, *v);
  return b;
}

std::string summary_line(const LipCheck& r) {
  return std::to_string(r.phones) + " phones; bilabials closed " + std::to_string(r.closed) + "/" +
         std::to_string(r.bilabials) +
         (r.closure_rate ? " (" + fmt(*r.closure_rate * 100, "%.0f") + " %)" : "") + ", gap median " + fmt(r.gap_median_mm) + " mm; open vowels " + fmt(r.open_vowel_mm) +
         " mm; contrast " + fmt(r.contrast_mm) + " mm; rounding " + fmt(r.rounding_ratio, "%.3f") +
         "; f/v gap " + fmt(r.fv_gap_mm) + " mm";
}

std::vector<PhoneSpan> spans_of(const align::Alignment& a) {
  std::vector<PhoneSpan> out;
  out.reserve(a.phones.size());
  for (const auto& p : a.phones) out.push_back({p.phone, p.start_s, p.end_s});
  return out;
}

std::string plot_name(size_t index, const std::string& file) {
  char b[16];
  std::snprintf(b, sizeof b, "%03zu_", index + 1);
  return b + fs::path(file).stem().string() + ".svg";
}

struct Options {
  std::string model, list, synthetic, templ, facekit, plot;
  uint64_t seed = 1, max_sequences = 0;
  bool argmax = false, truth = false, json = false, verbose = false;
};

class Evaluation {
 public:
  Evaluation(const Options& o, align::Aligner& aligner, std::array<uint32_t, 68> landmarks)
      : o_(o), aligner_(aligner), landmarks_(landmarks) {}

  // Aligns, measures, plots and records one recording; `where` names it in errors.
  Status add(const std::string& where, const std::string& file, const std::string& transcript,
             std::span<const float> audio, const std::function<Status(std::vector<LipShape>*, int*)>& shapes) {
    auto alignment = aligner_.align(audio, transcript);
    if (!alignment && !o_.synthetic.empty()) {
      // A synthetic split is a sample: a sequence the aligner cannot follow (pocketsphinx
      // loses some synthetic voices, docs/eval-real.md) is left out and counted, as one with
      // a word the dictionary lacks. A recording of the user's list is never skipped.
      skip(where + ": " + alignment.error().message());
      return Status::Ok();
    }
    if (!alignment) return Error(alignment.error()).context(where + ": " + file);
    std::vector<LipShape> frames;
    int fps = 30;
    if (Status st = shapes(&frames, &fps); !st.ok()) return Error(st.error()).context(where + ": " + file);
    const std::vector<PhoneSpan> phones = spans_of(*alignment);
    const LipCheck r = inference::lip_check(frames, fps, phones);
    total_.add(frames, fps, phones);
    json j = {{"file", file}, {"transcript", transcript}, {"audio_s", alignment->audio_s}};
    j.update(to_json(r));
    if (!o_.plot.empty()) {
      const std::string path = (fs::path(o_.plot) / plot_name(recordings_.size(), file)).string();
      std::vector<double> gap;
      gap.reserve(frames.size());
      for (const auto& s : frames) gap.push_back(s.gap_mm);
      MT_RETURN_IF_ERROR(write_phone_gap_plot(path, file + ": \"" + transcript + "\"", gap, fps,
                                              phones, inference::LipCheckOptions{}.closed_mm));
      j["plot"] = path;
    }
    if (!o_.json)
      std::cerr << "meshtalk-lab eval-real: [" << recordings_.size() + 1 << "] " << file << ": "
                << summary_line(r) << "\n";
    recordings_.push_back(std::move(j));
    return Status::Ok();
  }

  void skip(const std::string& what) {
    ++skipped_;
    if (!o_.json) std::cerr << "meshtalk-lab eval-real: skipped " << what << "\n";
  }

  json report(const std::string& source) const {
    json out = {{"source", source},
                {"model", o_.truth ? json() : json(o_.model)},
                {"seed", o_.seed},
                {"argmax", o_.argmax},
                {"skipped", skipped_},
                {"recordings", recordings_}};
    json t = to_json(total_.result());
    t["recordings"] = recordings_.size();
    out["total"] = t;
    return out;
  }
  LipCheck total() const { return total_.result(); }
  size_t count() const { return recordings_.size(); }

  const std::array<uint32_t, 68>& landmarks() const { return landmarks_; }

 private:
  const Options& o_;
  align::Aligner& aligner_;
  std::array<uint32_t, 68> landmarks_;
  inference::LipCheckAccumulator total_;
  json recordings_ = json::array();
  int64_t skipped_ = 0;
};

// The model's meshes of `audio` on `templ`, measured frame by frame.
Status model_shapes(const LoadedModel& m, std::span<const float> templ, std::span<const float> audio,
                    const Options& o, const std::array<uint32_t, 68>& lm,
                    std::vector<LipShape>* out, int* fps) {
  *fps = m.model->meta().fps;
  return animate_streaming(m.model, templ, audio, {o.seed, o.argmax},
                           [&](const inference::AnimatedFrame& f) {
                             out->push_back(inference::lip_shape(f.positions, lm));
                           });
}

}  // namespace

int cmd_eval_real(std::span<const std::string> argv) {
  Options o;
  Args args(
      "meshtalk-lab eval-real --model M (--list LIST.tsv | --synthetic DATASET/SPLIT "
      "[--max-sequences N] [--truth]) [--json] [--plot DIR] [--template FACE.obj] "
      "[--seed S] [--argmax]",
      "A lip check on real recordings: each recording of LIST (lines\n"
      "'recording.wav<TAB>transcript'; relative paths from the list's folder; '#' comments;\n"
      "*.raw is headerless 16 kHz mono s16le) is force-aligned to its transcript phone by\n"
      "phone (pocketsphinx), animated through the streaming runtime the device runs, and\n"
      "the lips are measured on the phones: bilabial closure rate, median gap on /p b m/,\n"
      "opening on open vowels, contrast, rounding, /f v/ (docs/eval-real.md).");
  args.option("--model", &o.model, "M", "exported model (.pt, float or int8); not with --truth")
      .option("--list", &o.list, "TSV", "the recordings and their transcripts")
      .option("--synthetic", &o.synthetic, "SPLIT",
              "instead of --list: the sequences of a dataset split (meshtalk-lab dataset), their "
              "audio aligned with their text")
      .option("--max-sequences", &o.max_sequences, "N", "with --synthetic: the first N only")
      .flag("--truth", &o.truth,
            "with --synthetic: measure the dataset's true meshes instead of the model's")
      .option("--template", &o.templ, "MESH",
              "the face for --list (default: the face model's "
              "neutral face; --synthetic uses each sequence's person)")
      .option("--plot", &o.plot, "DIR",
              "an SVG per recording: the lip gap over time with the "
              "aligned phones (created)")
      .option("--seed", &o.seed, "S", "sampling seed (default 1)")
      .flag("--argmax", &o.argmax, "most likely codes instead of sampling")
      .option("--facekit", &o.facekit, "DIR", "the face model folder")
      .flag("--verbose", &o.verbose, "pocketsphinx's log on stderr")
      .flag("--json", &o.json, "print one JSON object on stdout, no progress lines");
  if (auto code = args.parse(argv)) return *code;
  const auto usage = [](const std::string& m) {
    std::cerr << "meshtalk-lab eval-real: " << m << "\n";
    return kExitUsage;
  };
  if (o.list.empty() == o.synthetic.empty()) return usage("give one of --list and --synthetic");
  if (o.truth && o.synthetic.empty()) return usage("--truth needs --synthetic (real recordings have no true meshes)");
  if (o.truth && !o.model.empty()) return usage("--truth measures the dataset's meshes: no --model");
  if (!o.truth && o.model.empty()) return usage("--model is required (or --synthetic with --truth)");
  if (o.max_sequences && o.synthetic.empty()) return usage("--max-sequences needs --synthetic");
  if (!o.templ.empty() && !o.synthetic.empty())
    return usage("--template is for --list; --synthetic animates each sequence's own person");
  install_stop_signals();

  // Check what can be checked before the long part: the list, its files, every word.
  std::vector<ListEntry> entries;
  if (!o.list.empty()) {
    auto e = read_list(o.list);
    if (!e) return fail(e.error().message());
    entries = std::move(*e);
  }
  align::AlignerOptions ao;
  ao.verbose = o.verbose;
  auto aligner = align::Aligner::create(ao);
  if (!aligner) return fail(aligner.error().message());
  for (const auto& e : entries)
    for (const auto& w : align::transcript_words(e.transcript))
      if (auto p = (*aligner)->pronunciations(w); !p)
        return fail(e.where + ": " + p.error().message());
  if (!o.plot.empty()) {
    std::error_code ec;
    fs::create_directories(o.plot, ec);
    if (!fs::is_directory(o.plot)) return fail("cannot create the plot folder " + o.plot);
  }

  std::optional<LoadedModel> loaded;
  if (!o.truth) {
    auto m = load_model(o.model, o.templ, o.facekit);
    if (!m) return fail(m.error().message());
    loaded = std::move(*m);
  }

  if (!o.list.empty()) {
    auto dir = facekit::find_facekit_dir(o.facekit);
    if (!dir) return fail(dir.error().message());
    auto face = facekit::FaceModel::load(*dir);
    if (!face) return fail(face.error().message());
    if (face->vertex_count() != loaded->model->meta().vertex_count)
      return fail("the face model in " + *dir + " has " + std::to_string(face->vertex_count()) +
                  " vertices, the model animates " +
                  std::to_string(loaded->model->meta().vertex_count) + " (landmarks need its topology)");
    std::array<uint32_t, 68> lm{};
    std::copy(face->landmarks().begin(), face->landmarks().end(), lm.begin());
    Evaluation ev(o, **aligner, lm);
    for (const auto& e : entries) {
      auto audio = read_audio_16k(e.path);
      if (!audio) return fail(e.where + ": " + audio.error().message());
      Status st = ev.add(e.where, e.given, e.transcript, *audio,
                         [&](std::vector<LipShape>* out, int* fps) {
                           return model_shapes(*loaded, loaded->templ.positions, *audio, o, lm, out, fps);
                         });
      if (!st.ok()) return fail(st.error().message());
    }
    if (o.json)
      std::cout << ev.report("list").dump() << "\n";
    else
      std::cout << "total over " << ev.count() << " recordings: " << summary_line(ev.total()) << "\n";
    return 0;
  }

  auto split = EvalSplit::open(o.synthetic, o.facekit);
  if (!split) return fail(split.error().message());
  if (loaded && split->vertex_count() != loaded->model->meta().vertex_count)
    return fail(o.synthetic + ": " + std::to_string(split->vertex_count()) +
                " vertices, the model animates " + std::to_string(loaded->model->meta().vertex_count));
  Evaluation ev(o, **aligner, split->landmarks());
  const size_t n = o.max_sequences ? std::min<size_t>(split->size(), o.max_sequences) : split->size();
  for (size_t i = 0; i < n; ++i) {
    if (stop_requested()) return fail("interrupted after " + std::to_string(i) + " sequences");
    const std::string& dir = split->sequence_dir(i);
    auto item = split->load(i);
    if (!item) return fail(item.error().message());
    // The generator draws words from a word list, not all of which the CMU dictionary knows:
    // such a sequence cannot be aligned, and is left out (and counted).
    bool known = true;
    for (const auto& w : align::transcript_words(item->text))
      if (auto p = (*aligner)->pronunciations(w); !p) {
        ev.skip(dir + ": " + p.error().message());
        known = false;
        break;
      }
    if (!known) continue;
    const auto& lm = ev.landmarks();
    Status st = ev.add(dir, fs::path(dir).filename().string(), item->text, item->audio,
                       [&](std::vector<LipShape>* out, int* fps) -> Status {
                         if (!o.truth)
                           return model_shapes(*loaded, item->templ, item->audio, o, lm, out, fps);
                         *fps = split->fps();
                         const size_t stride = size_t{split->vertex_count()} * 3;
                         for (uint32_t f = 0; f < item->frames; ++f)
                           out->push_back(inference::lip_shape(
                               std::span<const float>(item->truth).subspan(f * stride, stride), lm));
                         return Status::Ok();
                       });
    if (!st.ok()) return fail(st.error().message());
  }
  if (ev.count() == 0) return fail(o.synthetic + ": no sequence could be aligned");
  if (o.json)
    std::cout << ev.report(o.truth ? "synthetic-truth" : "synthetic").dump() << "\n";
  else
    std::cout << "total over " << ev.count() << " sequences: " << summary_line(ev.total()) << "\n";
  return 0;
}

}  // namespace mt::cli
