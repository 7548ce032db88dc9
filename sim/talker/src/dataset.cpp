#include "mt/talker/dataset.h"

#include <algorithm>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <thread>
#include <vector>

#include "mt/core/log.h"
#include "mt/facekit/region_masks.h"
#include "mt/sim/wav_file.h"
#include "mt/talker/animation.h"
#include "mt/talker/sentences.h"
#include "mt/talker/speech_engine.h"
#include "mt/talker/voices.h"

namespace mt::talker {
namespace {

namespace fs = std::filesystem;
using nlohmann::ordered_json;

static_assert(std::endian::native == std::endian::little, "weights.f32 is written little-endian");

constexpr int kFormatVersion = 1;
constexpr int kFps = 30;
constexpr Split kSplits[] = {Split::kTrain, Split::kVal, Split::kTest};

// SplitMix64 step: seeds for every identity, voice and sequence from the one dataset seed.
uint64_t mix(uint64_t a, uint64_t b) {
  uint64_t x = a ^ (b + 0x9e3779b97f4a7c15ull + (a << 6) + (a >> 2));
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

// Identity coefficients c ~ N(0, 1) (DESIGN.md), by Box-Muller on SplitMix64 so that the
// numbers do not depend on the standard library's distributions.
std::vector<float> identity_coefficients(uint64_t seed, uint32_t count) {
  std::vector<float> c(count);
  uint64_t state = seed;
  auto uniform = [&] {
    state = mix(state, 0x51ed2701);
    return (static_cast<double>(state >> 11) + 0.5) * (1.0 / 9007199254740992.0);
  };
  for (uint32_t k = 0; k < count; k += 2) {
    const double r = std::sqrt(-2.0 * std::log(uniform()));
    const double a = 2.0 * 3.14159265358979323846 * uniform();
    c[k] = static_cast<float>(r * std::cos(a));
    if (k + 1 < count) c[k + 1] = static_cast<float>(r * std::sin(a));
  }
  return c;
}

struct Person {
  Split split;
  uint32_t identity_id;
  std::vector<float> identity;
  Voice voice;
  uint64_t seed;
};

struct Sequence {
  std::size_t person;
  std::string name;  // seq_000123, numbered within its split
  std::string text;
  uint64_t seed;
};

ordered_json engine_list(const std::vector<Engine>& engines) {
  ordered_json a = ordered_json::array();
  for (Engine e : engines) a.push_back(engine_name(e));
  return a;
}

ordered_json options_json(const DatasetOptions& o) {
  return ordered_json{{"seed", o.seed},
                      {"train_identities", o.train_identities},
                      {"val_identities", o.val_identities},
                      {"test_identities", o.test_identities},
                      {"sentences_per_identity", o.sentences_per_identity},
                      {"topology", o.topology == facekit::Topology::kNarrow ? "narrow" : "full"},
                      {"voices", o.personal_voices ? "personal" : "bank"},
                      {"engines", engine_list(o.engines)}};
}

Status write_file(const fs::path& path, const std::string& bytes) {
  std::ofstream f(path, std::ios::binary | std::ios::trunc);
  f.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  f.close();
  if (!f) return Error(Errc::kIo, "cannot write " + path.string());
  return Status::Ok();
}

// Writes dataset.json atomically (temp file + rename).
Status write_dataset_json(const fs::path& dir, const ordered_json& j) {
  const fs::path tmp = dir / "dataset.json.tmp";
  MT_RETURN_IF_ERROR(write_file(tmp, j.dump(1) + "\n"));
  std::error_code ec;
  fs::rename(tmp, dir / "dataset.json", ec);
  if (ec) return Error(Errc::kIo, "cannot rename " + tmp.string() + ": " + ec.message());
  return Status::Ok();
}

// An existing dataset.json must describe the same options; returns the differing key.
Status check_resumable(const fs::path& dir, const ordered_json& options) {
  std::ifstream f(dir / "dataset.json");
  if (!f) return Status::Ok();
  ordered_json old;
  try {
    old = ordered_json::parse(f);
  } catch (const std::exception& e) {
    return Error(Errc::kCorrupt, (dir / "dataset.json").string() + " does not parse: " + e.what());
  }
  if (!old.contains("options")) {
    return Error(Errc::kCorrupt, (dir / "dataset.json").string() + " has no \"options\"");
  }
  for (const auto& [key, value] : options.items()) {
    if (!old["options"].contains(key) || old["options"][key] != value) {
      return Error(Errc::kInvalidArgument,
                   dir.string() + " holds a dataset made with " + key + " = " +
                       (old["options"].contains(key) ? old["options"][key].dump() : "?") +
                       ", not " + value.dump() + ": choose another --out or the same options");
    }
  }
  return Status::Ok();
}

}  // namespace

Expected<DatasetSummary> generate_dataset(const DatasetOptions& o,
                                          const std::function<void(const DatasetProgress&)>& progress) {
  const auto t0 = std::chrono::steady_clock::now();
  if (o.out_dir.empty()) return Error(Errc::kInvalidArgument, "dataset: no output folder given");
  if (o.train_identities + o.val_identities + o.test_identities == 0) {
    return Error(Errc::kInvalidArgument, "dataset: no identities asked for");
  }
  if (o.sentences_per_identity == 0 || o.sentences_per_identity > 100000) {
    return Error(Errc::kInvalidArgument, "dataset: sentences_per_identity = " +
                                             std::to_string(o.sentences_per_identity) +
                                             " (allowed 1..100000)");
  }

  auto dir = facekit::find_facekit_dir(o.facekit_dir);
  if (!dir.ok()) return dir.error();
  auto model = facekit::FaceModel::load(*dir, o.topology);
  if (!model.ok()) return model.error();
  auto masks = facekit::compute_region_masks(*model);
  if (!masks.ok()) return masks.error();
  auto animator = Puppeteer::create(*model);
  if (!animator.ok()) return animator.error();
  auto words = WordList::load();
  if (!words.ok()) return words.error();
  if (o.engines.empty()) return Error(Errc::kInvalidArgument, "dataset: no speech engine given");

  // The plan: people, then their sentences, all from the seed alone.
  std::vector<Person> people;
  std::vector<Sequence> sequences;
  const uint32_t counts[3] = {o.train_identities, o.val_identities, o.test_identities};
  uint32_t next_id = 0;
  for (int si = 0; si < 3; ++si) {
    const Split split = kSplits[si];
    std::vector<Voice> voices;
    for (const Voice& v : voices_for_split(split)) {
      if (std::find(o.engines.begin(), o.engines.end(), v.engine) != o.engines.end()) {
        voices.push_back(v);
      }
    }
    if (counts[si] > 0 && voices.empty()) {
      return Error(Errc::kInvalidArgument, std::string("dataset: the bank has no ") +
                                               split_name(split) + " voice of the engines " +
                                               engine_list(o.engines).dump());
    }
    uint32_t seq_in_split = 0;
    for (uint32_t i = 0; i < counts[si]; ++i, ++next_id) {
      Person p;
      p.split = split;
      p.identity_id = next_id;
      p.seed = mix(o.seed, 0x1000000 + next_id);
      p.identity = identity_coefficients(mix(p.seed, 1), model->identity_count());
      p.voice = voices[mix(p.seed, 2) % voices.size()];
      if (split == Split::kTrain && o.personal_voices) p.voice = personal_voice(p.voice, mix(p.seed, 5));
      SentenceGenerator sentences(mix(p.seed, 3), split, *words);
      for (uint32_t j = 0; j < o.sentences_per_identity; ++j) {
        char name[32];
        std::snprintf(name, sizeof name, "seq_%06u", seq_in_split++);
        sequences.push_back({people.size(), name, sentences.next(), mix(p.seed, 0x100 + j)});
      }
      people.push_back(std::move(p));
    }
  }

  // Start every engine the people use before the workers start (each keeps its own helper
  // processes; speech.h: fork before threads), and fail early when one is not installed.
  for (Engine e : o.engines) {
    const bool used = std::any_of(people.begin(), people.end(),
                                  [&](const Person& p) { return p.voice.engine == e; });
    if (!used) continue;
    auto engine = speech_engine(e);
    if (!engine.ok()) return engine.error().context("dataset");
  }

  const fs::path out(o.out_dir);
  std::error_code ec;
  for (Split s : kSplits) {
    fs::create_directories(out / split_name(s), ec);
    if (ec) return Error(Errc::kIo, "cannot create " + (out / split_name(s)).string() + ": " + ec.message());
  }
  const ordered_json options = options_json(o);
  MT_RETURN_IF_ERROR(check_resumable(out, options));
  ordered_json head{{"format_version", kFormatVersion}, {"complete", false}, {"options", options}};
  MT_RETURN_IF_ERROR(write_dataset_json(out, head));

  // Workers take sequences in order; each one is independent of the others.
  std::atomic<std::size_t> next{0};
  std::atomic<bool> failed{false};
  std::mutex mu;  // guards first_error, the progress callback, and the counters below
  std::optional<Error> first_error;
  std::vector<double> seconds(sequences.size(), 0.0);
  std::vector<uint32_t> frames(sequences.size(), 0);
  DatasetProgress prog;
  prog.total = sequences.size();
  uint64_t resumed = 0;

  auto fail = [&](Error e) {
    std::lock_guard lock(mu);
    if (!first_error) first_error = std::move(e);
    failed = true;
  };

  auto work = [&] {
    for (;;) {
      const std::size_t i = next.fetch_add(1);
      if (i >= sequences.size() || failed) return;
      const Sequence& seq = sequences[i];
      const Person& person = people[seq.person];
      const fs::path final_dir = out / split_name(person.split) / seq.name;
      const fs::path meta_path = final_dir / "meta.json";
      bool reused = false;
      if (fs::exists(meta_path)) {
        std::ifstream f(meta_path);
        try {
          const auto meta = ordered_json::parse(f);
          frames[i] = meta.at("frames").get<uint32_t>();
          seconds[i] = meta.at("duration_s").get<double>();
          reused = true;
        } catch (const std::exception&) {
          std::error_code rm;
          fs::remove_all(final_dir, rm);  // a damaged sequence is made again
        }
      }
      if (!reused) {
        auto u = synthesize(seq.text, person.voice);
        if (!u.ok()) return fail(u.error().context(final_dir.string()));
        auto anim = animator->animate(*u, person.identity, SpeakerStyle::random(mix(person.seed, 4)),
                                      seq.seed);
        if (!anim.ok()) return fail(anim.error().context(final_dir.string()));
        const fs::path tmp = final_dir.string() + ".tmp";
        std::error_code e2;
        fs::remove_all(tmp, e2);
        fs::create_directories(tmp, e2);
        if (e2) return fail(Error(Errc::kIo, "cannot create " + tmp.string() + ": " + e2.message()));
        if (Status s = sim::write_wav((tmp / "audio.wav").string(), u->audio); !s.ok()) return fail(s.error());
        const auto* bytes = reinterpret_cast<const char*>(anim->weights.data());
        if (Status s = write_file(tmp / "weights.f32",
                                  std::string(bytes, anim->weights.size() * sizeof(float)));
            !s.ok()) {
          return fail(s.error());
        }
        ordered_json phonemes = ordered_json::array();
        for (const Phoneme& p : u->phonemes) {
          phonemes.push_back({{"symbol", p.symbol},
                              {"start_s", p.start_s},
                              {"end_s", p.end_s},
                              {"stress", p.stress},
                              {"word_start", p.word_start}});
        }
        ordered_json meta{{"split", split_name(person.split)},
                          {"identity_id", person.identity_id},
                          {"identity", person.identity},
                          {"voice", ordered_json::parse(person.voice.to_json())},
                          {"text", seq.text},
                          {"phonemes", phonemes},
                          {"frames", anim->frames},
                          {"duration_s", u->duration_s()},
                          {"seed", seq.seed}};
        if (Status s = write_file(tmp / "meta.json", meta.dump(1) + "\n"); !s.ok()) return fail(s.error());
        fs::rename(tmp, final_dir, e2);
        if (e2) return fail(Error(Errc::kIo, "cannot rename " + tmp.string() + ": " + e2.message()));
        frames[i] = anim->frames;
        seconds[i] = u->duration_s();
      }
      std::lock_guard lock(mu);
      ++prog.done;
      if (reused) {
        ++resumed;
      } else {
        prog.audio_s += seconds[i];
      }
      if (progress) progress(prog);
    }
  };

  const unsigned jobs = o.jobs > 0 ? o.jobs : std::max(1u, std::thread::hardware_concurrency());
  std::vector<std::thread> threads;
  for (unsigned t = 0; t < jobs; ++t) threads.emplace_back(work);
  for (auto& t : threads) t.join();
  if (first_error) return *first_error;

  MT_RETURN_IF_ERROR(facekit::write_masks_json((out / "masks.json").string(), *masks));
  DatasetSummary summary;
  summary.sequences = sequences.size();
  summary.resumed = resumed;
  ordered_json splits = ordered_json::object();
  ordered_json identities = ordered_json::object();
  ordered_json hours = ordered_json::object();
  ordered_json voice_counts = ordered_json::object();
  for (int si = 0; si < 3; ++si) {
    std::set<std::string> voice_names;
    for (const Person& p : people) {
      if (p.split == kSplits[si]) voice_names.insert(p.voice.describe());
    }
    summary.voices[si] = voice_names.size();
    voice_counts[split_name(kSplits[si])] = voice_names.size();
    ordered_json names = ordered_json::array();
    for (std::size_t i = 0; i < sequences.size(); ++i) {
      if (people[sequences[i].person].split != kSplits[si]) continue;
      names.push_back(sequences[i].name);
      summary.audio_s[si] += seconds[i];
      summary.frames += frames[i];
    }
    splits[split_name(kSplits[si])] = names;
    identities[split_name(kSplits[si])] = counts[si];
    hours[split_name(kSplits[si])] = summary.audio_s[si] / 3600.0;
  }
  ordered_json ds{{"format_version", kFormatVersion},
                  {"complete", true},
                  {"options", options},
                  {"seed", o.seed},
                  {"sample_rate", kSpeechSampleRate},
                  {"fps", kFps},
                  {"topology", options["topology"]},
                  {"vertex_count", model->vertex_count()},
                  {"triangle_count", model->triangle_count()},
                  {"expression_names", model->expression_names()},
                  {"identity_modes", model->identity_count()},
                  {"splits", splits},
                  {"identities", identities},
                  {"hours", hours},
                  {"voice_counts", voice_counts},
                  {"description", "meshtalk-edge synthetic talkers: ICT FaceKit identities c ~ N(0,1), "
                                  "speech of " + engine_list(o.engines).dump() +
                                  ", dominance-function visemes, renewal-process blinks; "
                                  "generator format 1"}};
  MT_RETURN_IF_ERROR(write_dataset_json(out, ds));
  summary.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return summary;
}

Expected<SequenceData> read_sequence(const std::string& seq_dir) {
  const fs::path dir(seq_dir);
  const fs::path meta_path = dir / "meta.json";
  const fs::path ds_path = dir.parent_path().parent_path() / "dataset.json";
  auto parse = [](const fs::path& p) -> Expected<ordered_json> {
    std::ifstream f(p);
    if (!f) return Error(Errc::kNotFound, "cannot open " + p.string());
    try {
      return ordered_json::parse(f);
    } catch (const std::exception& e) {
      return Error(Errc::kCorrupt, p.string() + " does not parse: " + e.what());
    }
  };
  auto meta = parse(meta_path);
  if (!meta.ok()) return meta.error();
  auto ds = parse(ds_path);
  if (!ds.ok()) return ds.error();
  SequenceData out;
  out.dir = dir.string();
  out.audio_path = (dir / "audio.wav").string();
  try {
    if (ds->at("format_version").get<int>() != kFormatVersion) {
      return Error(Errc::kCorrupt, ds_path.string() + ": format_version " +
                                       ds->at("format_version").dump() + " (this build reads 1)");
    }
    out.topology = ds->at("topology").get<std::string>() == "full" ? facekit::Topology::kFull
                                                                    : facekit::Topology::kNarrow;
    out.channels = static_cast<uint32_t>(ds->at("expression_names").size());
    out.frames = meta->at("frames").get<uint32_t>();
    out.text = meta->at("text").get<std::string>();
    if (meta->contains("voice") && meta->at("voice").contains("name"))
      out.voice = meta->at("voice").at("name").get<std::string>();
    out.engine = "espeak-ng";
    if (meta->contains("voice") && meta->at("voice").contains("engine"))
      out.engine = meta->at("voice").at("engine").get<std::string>();
    out.identity = meta->at("identity").get<std::vector<float>>();
  } catch (const std::exception& e) {
    return Error(Errc::kCorrupt, meta_path.string() + " or " + ds_path.string() +
                                     ": missing or mistyped field: " + e.what());
  }
  const fs::path wpath = dir / "weights.f32";
  std::ifstream wf(wpath, std::ios::binary | std::ios::ate);
  if (!wf) return Error(Errc::kNotFound, "cannot open " + wpath.string());
  const auto bytes = static_cast<std::size_t>(wf.tellg());
  const std::size_t want = std::size_t{out.frames} * out.channels * sizeof(float);
  if (bytes != want) {
    return Error(Errc::kCorrupt, wpath.string() + " holds " + std::to_string(bytes) +
                                     " bytes, not frames x channels x 4 = " + std::to_string(want));
  }
  out.weights.resize(std::size_t{out.frames} * out.channels);
  wf.seekg(0);
  wf.read(reinterpret_cast<char*>(out.weights.data()), static_cast<std::streamsize>(bytes));
  if (!wf) return Error(Errc::kIo, "cannot read " + wpath.string());
  return out;
}

}  // namespace mt::talker
