// meshtalk-lab dataset: the synthetic training data (sim/talker/dataset.h, docs/dataset-format.md).
#include <algorithm>
#include <cinttypes>
#include <cstdio>
#include <iostream>

#include "args.h"
#include "lab_commands.h"
#include "mt/core/json.h"
#include "mt/talker/dataset.h"
#include "progress.h"

namespace mt::cli {

int cmd_dataset(std::span<const std::string> argv) {
  talker::DatasetOptions o;
  std::string topology = "narrow";
  bool json = false, quiet = false, bank_voices = false;
  std::string engines = "espeak-ng,flite,festival";
  Args args(
      "meshtalk-lab dataset --out DIR [--train-identities N] [--val-identities N] "
      "[--test-identities N] [--sentences-per-identity M] [--seed S] [options]",
      "Generate synthetic talking faces: identities of the face model saying generated\n"
      "sentences in the voices of its speech engines (espeak-ng, and flite and festival\n"
      "voices of recorded speakers), with phoneme-driven lips and a free upper face.\n"
      "Splits are disjoint in people, sentences and voices. The same options give the\n"
      "same bytes; running again on an interrupted folder finishes it.");
  args.option("--out", &o.out_dir, "DIR", "dataset folder (created)", Args::kRequired)
      .option("--train-identities", &o.train_identities, "N", "people in train (default 150)")
      .option("--val-identities", &o.val_identities, "N", "people in val (default 20)")
      .option("--test-identities", &o.test_identities, "N", "people in test (default 40)")
      .option("--sentences-per-identity", &o.sentences_per_identity, "M",
              "sentences each person says (default 10)")
      .option("--seed", &o.seed, "S", "seed of everything (default 1)")
      .option("--facekit", &o.facekit_dir, "DIR", "face model folder (default: MT_FACEKIT, then "
              "../shared/facekit)")
      .choice("--topology", &topology, {"narrow", "full"}, "face area (default narrow: 6,706 "
              "vertices)")
      .flag("--bank-voices", &bank_voices, "training people take the training voices of the "
            "bank as they are (default: each has a voice of their own: another espeak-ng "
            "variant, or a recorded speaker's with another shift, and pitch, range and rate)")
      .option("--engines", &engines, "LIST", "comma-separated speech engines whose voices people "
              "take (default espeak-ng,flite,festival; --engines espeak-ng --bank-voices: the "
              "first shipped model's 16 voices)")
      .option("--jobs", &o.jobs, "N", "worker threads (default: one per core)")
      .flag("--quiet", &quiet, "no progress bar")
      .flag("--json", &json, "print one JSON summary line on stdout at the end");
  if (auto code = args.parse(argv)) return *code;
  o.personal_voices = !bank_voices;
  o.engines.clear();
  for (std::size_t at = 0; at <= engines.size();) {
    const std::size_t comma = std::min(engines.find(',', at), engines.size());
    auto e = talker::parse_engine(engines.substr(at, comma - at));
    if (!e.ok()) {
      std::cerr << "meshtalk-lab dataset: --engines " << engines << ": " << e.error().message()
                << "\n";
      return 2;
    }
    if (std::find(o.engines.begin(), o.engines.end(), *e) == o.engines.end()) o.engines.push_back(*e);
    at = comma + 1;
  }
  o.topology = topology == "full" ? facekit::Topology::kFull : facekit::Topology::kNarrow;

  const uint64_t total = uint64_t{o.train_identities + o.val_identities + o.test_identities} *
                         o.sentences_per_identity;
  Progress bar("dataset", total, !quiet);
  const auto t0 = std::chrono::steady_clock::now();
  auto summary = talker::generate_dataset(o, [&](const talker::DatasetProgress& p) {
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    char detail[96];
    const double left =
        p.done > 0 ? wall * static_cast<double>(p.total - p.done) / static_cast<double>(p.done) : 0;
    std::snprintf(detail, sizeof detail, "%.2f h of audio, %.0f s left", p.audio_s / 3600, left);
    bar.update(p.done, detail);
  });
  if (!summary.ok()) {
    bar.abort();
    std::cerr << "meshtalk-lab dataset: " << summary.error().message() << "\n";
    return 1;
  }
  const double hours = (summary->audio_s[0] + summary->audio_s[1] + summary->audio_s[2]) / 3600;
  if (json) {
    JsonObject j;
    j.add("out", o.out_dir)
        .add("sequences", summary->sequences)
        .add("resumed", summary->resumed)
        .add("frames", summary->frames)
        .add("train_hours", summary->audio_s[0] / 3600)
        .add("val_hours", summary->audio_s[1] / 3600)
        .add("test_hours", summary->audio_s[2] / 3600)
        .add("train_voices", summary->voices[0])
        .add("val_voices", summary->voices[1])
        .add("test_voices", summary->voices[2])
        .add("wall_s", summary->wall_s);
    std::cout << j.str() << "\n";
  } else {
    std::fprintf(stderr, "wrote %" PRIu64 " sequences (%.2f h of audio, %" PRIu64
                         " kept from before; %" PRIu64 "/%" PRIu64 "/%" PRIu64
                         " train/val/test voices) to %s in %.0f s\n",
                 summary->sequences, hours, summary->resumed, summary->voices[0],
                 summary->voices[1], summary->voices[2], o.out_dir.c_str(), summary->wall_s);
  }
  return 0;
}

}  // namespace mt::cli
