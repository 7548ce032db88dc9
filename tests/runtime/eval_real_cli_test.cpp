// `meshtalk-lab eval-real`, run as a subprocess on the tiny models and dataset of the test_models
// fixture and on recordings pocketsphinx-testdata ships. Skips without the pocketsphinx model.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "../support/subprocess.h"
#include "mt/facekit/face_model.h"
#include "mt/inference/metrics.h"
#include "mt/sim/wav_file.h"
#include "mt/talker/dataset.h"

namespace mt::inference {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using mt::testing::Outcome;

const std::string kModels = MT_TEST_MODELS;
const std::string kInt8 = kModels + "/model_int8.pt";
const std::string kDataset = kModels + "/dataset";
const std::string kGoForward = "/usr/share/pocketsphinx/test/data/goforward.raw";
const std::string kAcousticModel = "/usr/share/pocketsphinx/model/en-us/en-us/mdef";

Outcome meshtalk(const std::vector<std::string>& args) {
  return mt::testing::run_program(MESHTALK_LAB_BIN, args, std::chrono::seconds(300));
}

nlohmann::json parse(const std::string& s) {
  try {
    return nlohmann::json::parse(s);
  } catch (const std::exception&) {
    ADD_FAILURE() << "not JSON: " << s;
    return {};
  }
}

fs::path scratch(const std::string& tag) {
  const fs::path p = fs::temp_directory_path() / ("mt-evalreal-" + tag + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

void write(const fs::path& p, const std::string& text) { std::ofstream(p) << text; }

std::string read(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

bool have_pocketsphinx() { return fs::exists(kAcousticModel) && fs::exists(kGoForward); }

const facekit::FaceModel& face() {
  static const facekit::FaceModel f = [] {
    auto m = facekit::FaceModel::load(*facekit::find_facekit_dir(""));
    EXPECT_TRUE(m.ok());
    return std::move(*m);
  }();
  return f;
}

std::array<uint32_t, 68> landmarks() {
  std::array<uint32_t, 68> lm{};
  std::copy(face().landmarks().begin(), face().landmarks().end(), lm.begin());
  return lm;
}

// A dataset of one sequence copied from the fixture's test split, its weights replaced by
// `weights` (frames × channels; empty: kept).
fs::path one_sequence_dataset(const fs::path& dir, const std::string& seq,
                              const std::vector<float>& weights) {
  auto info = nlohmann::json::parse(read(kDataset + "/dataset.json"));
  info["splits"] = {{"test", {seq}}};
  write(dir / "dataset.json", info.dump());
  fs::copy_file(kDataset + "/masks.json", dir / "masks.json");
  const fs::path from = fs::path(kDataset) / "test" / seq, to = dir / "test" / seq;
  fs::create_directories(to);
  for (const char* f : {"audio.wav", "meta.json", "weights.f32"}) fs::copy_file(from / f, to / f);
  if (!weights.empty())
    std::ofstream(to / "weights.f32", std::ios::binary)
        .write(reinterpret_cast<const char*>(weights.data()),
               static_cast<std::streamsize>(weights.size() * sizeof(float)));
  return dir / "test";
}

// ---- the metric on true meshes ---------------------------------------------------------

// The first test sequence's true lips close on every bilabial by the dataset's own phoneme
// timings (checked here first, without the aligner); measured through the aligner on its
// audio and text, they score 100 %.
TEST(MeshtalkEvalReal, TrueLipsThatCloseOnEveryBilabialScoreOneHundredPercent) {
  if (!have_pocketsphinx()) GTEST_SKIP() << "pocketsphinx-en-us / -testdata absent";
  const std::string seq_dir = kDataset + "/test/seq_000000";
  auto seq = talker::read_sequence(seq_dir);
  ASSERT_TRUE(seq.ok()) << seq.error().message();
  const size_t stride = size_t{face().vertex_count()} * 3;
  std::vector<float> templ(stride), mesh(stride);
  ASSERT_TRUE(face().identity_face(seq->identity, templ).ok());
  std::vector<LipShape> shapes;
  for (uint32_t f = 0; f < seq->frames; ++f) {
    ASSERT_TRUE(face().apply_expression(
        templ, std::span(seq->weights).subspan(size_t{f} * seq->channels, seq->channels), mesh).ok());
    shapes.push_back(lip_shape(mesh, landmarks()));
  }
  std::vector<PhoneSpan> own;  // the generator's phonemes (espeak-ng symbols)
  const auto meta = nlohmann::json::parse(read(seq_dir + "/meta.json"));
  for (const auto& p : meta["phonemes"]) {
    const std::string s = p["symbol"];
    own.push_back({s == "p" || s == "b" || s == "m" ? s : "x", p["start_s"].get<double>(),
                   p["end_s"].get<double>()});
  }
  const LipCheck precondition = lip_check(shapes, 30, own);
  ASSERT_GT(precondition.bilabials, 0);
  ASSERT_EQ(precondition.closed, precondition.bilabials) << "the sequence no longer fits this test";

  const fs::path dir = scratch("truth");
  const Outcome sut = meshtalk({"eval-real", "--synthetic", one_sequence_dataset(dir, "seq_000000", {}).string(),
                                "--truth", "--json"});

  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  const auto j = parse(sut.out);
  EXPECT_EQ(j["source"], "synthetic-truth");
  ASSERT_EQ(j["recordings"].size(), 1u);
  const auto& t = j["total"];
  EXPECT_EQ(t["bilabials"], precondition.bilabials);  // the aligner found the same /p b m/
  EXPECT_EQ(t["closure_rate"], 1.0);
  EXPECT_LE(t["gap_median_mm"].get<double>(), 1.5);
  EXPECT_GT(t["contrast_mm"].get<double>(), 3.0);
  fs::remove_all(dir);
}

TEST(MeshtalkEvalReal, AFaceThatNeverMovesScoresZero) {
  if (!have_pocketsphinx()) GTEST_SKIP() << "pocketsphinx-en-us / -testdata absent";
  auto seq = talker::read_sequence(kDataset + "/test/seq_000000");
  ASSERT_TRUE(seq.ok()) << seq.error().message();
  const fs::path dir = scratch("still");
  // All weights zero: the person's neutral face in every frame.
  const fs::path split = one_sequence_dataset(dir, "seq_000000",
                                              std::vector<float>(seq->weights.size(), 0.0f));

  const Outcome sut = meshtalk({"eval-real", "--synthetic", split.string(), "--truth", "--json"});

  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  const auto t = parse(sut.out)["total"];
  EXPECT_GT(t["bilabials"].get<int>(), 0);
  EXPECT_EQ(t["closure_rate"], 0.0);
  EXPECT_NEAR(t["contrast_mm"].get<double>(), 0.0, 1e-6);
  fs::remove_all(dir);
}

// ---- real recordings through the model ---------------------------------------------------

TEST(MeshtalkEvalReal, MeasuresEachRecordingOfAListAndPlotsIt) {
  if (!have_pocketsphinx()) GTEST_SKIP() << "pocketsphinx-en-us / -testdata absent";
  const fs::path dir = scratch("list");
  fs::create_directories(dir / "rec");
  fs::copy_file(kGoForward, dir / "rec" / "goforward.raw");
  write(dir / "list.tsv",
        "# a comment, then a blank line\n\n"
        "rec/goforward.raw\tGo forward, ten meters.\n"
        "/usr/share/sounds/alsa/Front_Center.wav\tfront center\n");

  const Outcome sut = meshtalk({"eval-real", "--model", kInt8, "--list", (dir / "list.tsv").string(),
                                "--plot", (dir / "plots").string(), "--argmax", "--json"});

  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  EXPECT_EQ(sut.err, "");  // pocketsphinx's log silenced, no progress lines with --json
  const auto j = parse(sut.out);
  ASSERT_EQ(j["recordings"].size(), 2u);
  const auto& r = j["recordings"][0];
  EXPECT_EQ(r["file"], "rec/goforward.raw");
  EXPECT_EQ(r["transcript"], "Go forward, ten meters.");
  EXPECT_EQ(r["phones"], 16);   // g ow f ao r w er d t eh n m iy t er z
  EXPECT_EQ(r["bilabials"], 1);  // the m of meters
  EXPECT_EQ(r["open_vowels"], 1);  // ao
  EXPECT_EQ(r["fv"], 1);
  EXPECT_NEAR(r["frames"].get<double>(), 44580 * 30.0 / 16000, 1.0);
  for (const char* key : {"closure_rate", "gap_median_mm", "open_vowel_mm", "contrast_mm",
                          "fv_gap_mm", "rounded_width_mm", "spread_width_mm", "rounding_ratio"})
    EXPECT_TRUE(r[key].is_number()) << key;
  EXPECT_TRUE(j["recordings"][1]["gap_median_mm"].is_null());  // "front center": no /p b m/
  const auto& t = j["total"];
  EXPECT_EQ(t["recordings"], 2);
  EXPECT_EQ(t["phones"].get<int>(), 16 + j["recordings"][1]["phones"].get<int>());
  EXPECT_EQ(t["bilabials"], 1);
  EXPECT_EQ(t["gap_median_mm"], r["gap_median_mm"]);
  // The plot: the gap, one point per frame, and a label per aligned phone.
  const std::string svg = read(r["plot"].get<std::string>());
  const size_t at = svg.find("id=\"gap\"");
  ASSERT_NE(at, std::string::npos);
  const size_t from = svg.find("points=\"", at) + 8, to = svg.find('"', from);
  EXPECT_EQ(std::count(svg.begin() + static_cast<long>(from), svg.begin() + static_cast<long>(to), ','),
            r["frames"].get<long>());
  size_t labels = 0;
  for (size_t p = svg.find("class=\"phone\""); p != std::string::npos; p = svg.find("class=\"phone\"", p + 1))
    ++labels;
  EXPECT_EQ(labels, 16u);
  EXPECT_NE(svg.find("class=\"bilabial\""), std::string::npos);
  fs::remove_all(dir);
}

// ---- errors ------------------------------------------------------------------------------

TEST(MeshtalkEvalReal, AWordNotInTheDictionaryFailsNamingTheWordAndTheLine) {
  if (!have_pocketsphinx()) GTEST_SKIP() << "pocketsphinx-en-us / -testdata absent";
  const fs::path dir = scratch("oov");
  const std::string list = (dir / "list.tsv").string();
  write(list, "# comment\n" + kGoForward + "\tgo forward ten meters\n" + kGoForward +
                  "\tgo forwardly zqxvian meters\n");
  const Outcome sut = meshtalk({"eval-real", "--model", kInt8, "--list", list});
  EXPECT_EQ(sut.exit_code, 1);
  EXPECT_THAT(sut.err, HasSubstr(list + ":3"));
  EXPECT_THAT(sut.err, HasSubstr("'forwardly'"));
  EXPECT_THAT(sut.err, HasSubstr("not in the dictionary"));
  fs::remove_all(dir);
}

TEST(MeshtalkEvalReal, AMissingRecordingOrAMalformedLineIsNamed) {
  if (!have_pocketsphinx()) GTEST_SKIP() << "pocketsphinx-en-us / -testdata absent";
  const fs::path dir = scratch("bad");
  const std::string list = (dir / "list.tsv").string();
  write(list, kGoForward + "\tgo forward ten meters\n\nnothere.wav\thello\n");
  const Outcome missing = meshtalk({"eval-real", "--model", kInt8, "--list", list});
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_THAT(missing.err, HasSubstr(list + ":3"));
  EXPECT_THAT(missing.err, HasSubstr((dir / "nothere.wav").string()));
  write(list, kGoForward + " go forward ten meters\n");  // a space, not a tab
  const Outcome no_tab = meshtalk({"eval-real", "--model", kInt8, "--list", list});
  EXPECT_EQ(no_tab.exit_code, 1);
  EXPECT_THAT(no_tab.err, HasSubstr(list + ":1: expected 'recording<TAB>transcript'"));
  write(list, kGoForward + "\t  \n");
  const Outcome empty = meshtalk({"eval-real", "--model", kInt8, "--list", list});
  EXPECT_EQ(empty.exit_code, 1);
  EXPECT_THAT(empty.err, HasSubstr(list + ":1: no transcript"));
  fs::remove_all(dir);
}

TEST(MeshtalkEvalReal, AnAlignmentFailureNamesTheRecording) {
  if (!have_pocketsphinx()) GTEST_SKIP() << "pocketsphinx-en-us / -testdata absent";
  const fs::path dir = scratch("short");
  {
    std::ifstream in(kGoForward, std::ios::binary);
    std::vector<char> head(3200);  // 0.1 s
    in.read(head.data(), static_cast<std::streamsize>(head.size()));
    std::ofstream(dir / "short.raw", std::ios::binary).write(head.data(), static_cast<std::streamsize>(head.size()));
  }
  write(dir / "list.tsv", "short.raw\tgo forward ten meters\n");
  const Outcome sut = meshtalk({"eval-real", "--model", kInt8, "--list", (dir / "list.tsv").string()});
  EXPECT_EQ(sut.exit_code, 1);
  EXPECT_THAT(sut.err, HasSubstr("short.raw"));
  EXPECT_THAT(sut.err, HasSubstr("alignment failed"));
  fs::remove_all(dir);
}

// In a synthetic split a sequence the aligner cannot follow is a sample lost, not a failure:
// it is skipped and counted (a --list recording is an error instead, the test above).
TEST(MeshtalkEvalReal, ASyntheticSequenceThatCannotBeAlignedIsSkippedAndCounted) {
  if (!have_pocketsphinx()) GTEST_SKIP() << "pocketsphinx-en-us / -testdata absent";
  const fs::path dir = scratch("unalignable");
  const fs::path split = one_sequence_dataset(dir, "seq_000000", {});
  // The same sequence again, its audio cut to its first 0.1 s: too short for its text.
  auto info = nlohmann::json::parse(read(dir / "dataset.json"));
  info["splits"]["test"].push_back("seq_000001");
  write(dir / "dataset.json", info.dump());
  fs::copy(split / "seq_000000", split / "seq_000001");
  auto clip = sim::read_audio_file((split / "seq_000000/audio.wav").string());
  ASSERT_TRUE(clip.ok());
  clip->samples.resize(1600);
  ASSERT_TRUE(sim::write_wav((split / "seq_000001/audio.wav").string(), *clip).ok());

  const Outcome sut = meshtalk({"eval-real", "--synthetic", split.string(), "--truth", "--json"});

  ASSERT_EQ(sut.exit_code, 0) << sut.err;
  const auto j = parse(sut.out);
  EXPECT_EQ(j["skipped"], 1);
  EXPECT_EQ(j["total"]["recordings"], 1);
  fs::remove_all(dir);
}

TEST(MeshtalkEvalReal, TruthIsOnlyForSyntheticData) {
  const Outcome sut = meshtalk({"eval-real", "--list", "x.tsv", "--truth"});
  EXPECT_EQ(sut.exit_code, 2);
  EXPECT_THAT(sut.err, HasSubstr("--truth needs --synthetic"));
  const Outcome both = meshtalk({"eval-real", "--model", kInt8});
  EXPECT_EQ(both.exit_code, 2);
  EXPECT_THAT(both.err, HasSubstr("one of --list and --synthetic"));
}

}  // namespace
}  // namespace mt::inference
