// The dataset generator: format, determinism, disjoint splits, resuming, refusing a folder made
// with other options, and reading a sequence back.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "mt/facekit/region_masks.h"
#include "mt/sim/wav_file.h"
#include "mt/talker/animation.h"
#include "mt/talker/dataset.h"
#include "mt/talker/voices.h"

namespace mt::talker {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

class TempDir {
 public:
  TempDir() {
    std::string t = (fs::temp_directory_path() / "mt-dataset-XXXXXX").string();
    path_ = ::mkdtemp(t.data());
  }
  ~TempDir() { fs::remove_all(path_); }
  fs::path operator/(const std::string& s) const { return fs::path(path_) / s; }

 private:
  std::string path_;
};

std::string read_all(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  std::stringstream ss;
  ss << f.rdbuf();
  return ss.str();
}

json read_json(const fs::path& p) { return json::parse(read_all(p)); }

// Every file under `dir`, relative path -> bytes.
std::map<std::string, std::string> snapshot(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (e.is_regular_file()) files[fs::relative(e.path(), dir).string()] = read_all(e.path());
  }
  return files;
}

DatasetOptions small(const fs::path& out, unsigned jobs = 2) {
  DatasetOptions o;
  o.out_dir = out.string();
  o.train_identities = 3;
  o.val_identities = 1;
  o.test_identities = 2;
  o.sentences_per_identity = 2;
  o.seed = 11;
  o.jobs = jobs;
  return o;
}

class DatasetTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!facekit::find_facekit_dir("").ok()) GTEST_SKIP() << "no ../shared/facekit";
  }
  TempDir tmp_;
};

TEST_F(DatasetTest, WritesTheDocumentedFormat) {
  auto sut = generate_dataset(small(tmp_ / "ds"));
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(sut->sequences, 12u);

  const json ds = read_json(tmp_ / "ds/dataset.json");
  EXPECT_EQ(ds["format_version"], 1);
  EXPECT_EQ(ds["complete"], true);
  EXPECT_EQ(ds["vertex_count"], 6706);
  EXPECT_EQ(ds["expression_names"].size(), 53u);
  EXPECT_EQ(ds["splits"]["train"].size(), 6u);
  EXPECT_EQ(ds["splits"]["val"].size(), 2u);
  EXPECT_EQ(ds["splits"]["test"].size(), 4u);
  auto masks = facekit::read_masks_json((tmp_ / "ds/masks.json").string());
  ASSERT_TRUE(masks.ok()) << masks.error().to_string();
  EXPECT_EQ(masks->vertex_count(), 6706u);

  for (const char* split : {"train", "val", "test"}) {
    for (const auto& name : ds["splits"][split]) {
      const fs::path seq = tmp_ / "ds" / split / name.get<std::string>();
      const json meta = read_json(seq / "meta.json");
      auto audio = sim::read_audio_file((seq / "audio.wav").string());
      ASSERT_TRUE(audio.ok());
      EXPECT_EQ(audio->sample_rate, 16000);
      EXPECT_EQ(audio->channels, 1);
      const uint32_t frames = meta["frames"];
      EXPECT_EQ(frames, animation_frame_count(audio->frames()));
      EXPECT_EQ(fs::file_size(seq / "weights.f32"), std::size_t{frames} * 53 * 4);
      EXPECT_EQ(meta["identity"].size(), 100u);
      EXPECT_EQ(meta["split"], split);
      EXPECT_FALSE(meta["text"].get<std::string>().empty());
      double last_end = 0;
      for (const auto& p : meta["phonemes"]) {
        EXPECT_GE(p["start_s"].get<double>(), last_end - 1e-9);
        last_end = p["end_s"];
      }
      EXPECT_LE(last_end, audio->frames() / 16000.0 + 1e-6);
    }
  }
}

TEST_F(DatasetTest, TheSameSeedGivesTheSameBytesWhateverTheThreadCount) {
  ASSERT_TRUE(generate_dataset(small(tmp_ / "a", 1)).ok());
  ASSERT_TRUE(generate_dataset(small(tmp_ / "b", 2)).ok());
  auto other = small(tmp_ / "c", 2);
  other.seed = 12;
  ASSERT_TRUE(generate_dataset(other).ok());

  const auto a = snapshot(tmp_ / "a"), b = snapshot(tmp_ / "b"), c = snapshot(tmp_ / "c");
  EXPECT_EQ(a, b);
  EXPECT_NE(a.at("train/seq_000000/weights.f32"), c.at("train/seq_000000/weights.f32"));
}

TEST_F(DatasetTest, SplitsShareNoPersonSentenceOrVoice) {
  auto o = small(tmp_ / "ds");
  o.train_identities = 6;
  o.test_identities = 3;
  ASSERT_TRUE(generate_dataset(o).ok());
  std::map<std::string, std::set<std::string>> ids, texts, voices;
  const json ds = read_json(tmp_ / "ds/dataset.json");
  for (const char* split : {"train", "val", "test"}) {
    for (const auto& name : ds["splits"][split]) {
      const json meta = read_json(tmp_ / "ds" / split / name.get<std::string>() / "meta.json");
      ids[split].insert(std::to_string(meta["identity_id"].get<int>()));
      texts[split].insert(meta["text"]);
      voices[split].insert(meta["voice"]["name"]);
    }
  }
  for (auto* m : {&ids, &texts, &voices}) {
    for (const char* x : {"train", "val", "test"}) {
      for (const char* y : {"train", "val", "test"}) {
        if (std::string(x) >= y) continue;
        for (const auto& v : (*m)[x]) EXPECT_EQ((*m)[y].count(v), 0u) << v << " in " << x << " and " << y;
      }
    }
  }
  EXPECT_EQ(ids["train"].size(), 6u);
}

// The voice of every training person in `dir` (meta.json's "voice"), and of every other one.
std::map<std::string, std::vector<json>> voices_by_split(const fs::path& dir) {
  std::map<std::string, std::vector<json>> out;
  const json ds = read_json(dir / "dataset.json");
  for (const char* split : {"train", "val", "test"}) {
    for (const auto& name : ds["splits"][split]) {
      out[split].push_back(read_json(dir / split / name.get<std::string>() / "meta.json")["voice"]);
    }
  }
  return out;
}

TEST_F(DatasetTest, EachTrainingPersonSpeaksInAVoiceOfTheirOwnAndTheOthersInBankVoices) {
  auto o = small(tmp_ / "ds");
  o.train_identities = 5;
  o.sentences_per_identity = 1;
  ASSERT_TRUE(generate_dataset(o).ok());
  const auto sut = voices_by_split(tmp_ / "ds");
  std::set<std::string> train;
  for (const json& v : sut.at("train")) {
    EXPECT_NE(v["name"].get<std::string>().find('~'), std::string::npos) << v.dump();
    EXPECT_FALSE(find_voice(v["name"]).ok()) << v.dump();
    train.insert(v.dump());
  }
  EXPECT_EQ(train.size(), 5u);
  for (const char* split : {"val", "test"}) {
    for (const json& v : sut.at(split)) EXPECT_TRUE(find_voice(v["name"]).ok()) << v.dump();
  }
  const json ds = read_json(tmp_ / "ds/dataset.json");
  EXPECT_EQ(ds["options"]["voices"], "personal");
  EXPECT_EQ(ds["voice_counts"]["train"], 5);
}

TEST_F(DatasetTest, BankVoicesGiveTrainingPeopleTheBanksVoicesAsTheyAre) {
  auto o = small(tmp_ / "ds");
  o.sentences_per_identity = 1;
  o.personal_voices = false;
  ASSERT_TRUE(generate_dataset(o).ok());
  for (const auto& [split, voices] : voices_by_split(tmp_ / "ds")) {
    for (const json& v : voices) {
      auto bank = find_voice(v["name"]);
      ASSERT_TRUE(bank.ok()) << v.dump();
      EXPECT_EQ(v, json::parse(bank->to_json()));
    }
  }
  EXPECT_EQ(read_json(tmp_ / "ds/dataset.json")["options"]["voices"], "bank");
}

TEST_F(DatasetTest, EnginesChooseWhoseVoicesPeopleTakeAndMetaRecordsTheEngine) {
  auto o = small(tmp_ / "ds");
  o.train_identities = 12;
  o.test_identities = 8;
  o.sentences_per_identity = 1;
  ASSERT_TRUE(generate_dataset(o).ok());
  std::set<std::string> engines;
  for (const auto& [split, voices] : voices_by_split(tmp_ / "ds")) {
    for (const json& v : voices) {
      ASSERT_TRUE(v.contains("engine")) << v.dump();
      engines.insert(v["engine"].get<std::string>());
      auto seq = read_sequence((tmp_ / "ds" / split / "seq_000000").string());
      ASSERT_TRUE(seq.ok());
    }
  }
  EXPECT_EQ(engines.size(), 3u) << "12 + 1 + 8 people, three engines in every split";

  auto only = small(tmp_ / "espeak");
  only.sentences_per_identity = 1;
  only.engines = {Engine::kEspeak};
  ASSERT_TRUE(generate_dataset(only).ok());
  for (const auto& [split, voices] : voices_by_split(tmp_ / "espeak")) {
    for (const json& v : voices) EXPECT_EQ(v["engine"], "espeak-ng") << v.dump();
  }
  EXPECT_EQ(read_json(tmp_ / "espeak/dataset.json")["options"]["engines"], json::array({"espeak-ng"}));
}

TEST_F(DatasetTest, AnInterruptedRunIsFinishedAndGivesTheSameBytes) {
  ASSERT_TRUE(generate_dataset(small(tmp_ / "ds")).ok());
  const auto before = snapshot(tmp_ / "ds");
  // Simulate a crash: one sequence gone, another half-written.
  fs::remove_all(tmp_ / "ds/train/seq_000003");
  fs::rename(tmp_ / "ds/test/seq_000001", tmp_ / "ds/test/seq_000001.tmp");
  fs::remove(tmp_ / "ds/test/seq_000001.tmp/meta.json");

  auto sut = generate_dataset(small(tmp_ / "ds"));

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(sut->resumed, 10u);
  EXPECT_EQ(snapshot(tmp_ / "ds"), before);
}

TEST_F(DatasetTest, AFolderMadeWithOtherOptionsIsRefusedNamingTheOption) {
  ASSERT_TRUE(generate_dataset(small(tmp_ / "ds")).ok());
  auto o = small(tmp_ / "ds");
  o.seed = 99;
  auto sut = generate_dataset(o);
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kInvalidArgument);
  EXPECT_NE(sut.error().message().find("seed"), std::string::npos) << sut.error().message();
}

TEST_F(DatasetTest, ReadSequenceGivesBackTheWeights) {
  ASSERT_TRUE(generate_dataset(small(tmp_ / "ds")).ok());
  auto sut = read_sequence((tmp_ / "ds/val/seq_000001").string());
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(sut->channels, 53u);
  EXPECT_EQ(sut->weights.size(), std::size_t{sut->frames} * 53);
  EXPECT_EQ(sut->identity.size(), 100u);
  for (float w : sut->weights) ASSERT_TRUE(w >= 0.0f && w <= 1.0f);
}

TEST_F(DatasetTest, ATruncatedWeightsFileIsCorruptAndNamed) {
  ASSERT_TRUE(generate_dataset(small(tmp_ / "ds")).ok());
  fs::resize_file(tmp_ / "ds/train/seq_000000/weights.f32", 100);
  auto sut = read_sequence((tmp_ / "ds/train/seq_000000").string());
  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kCorrupt);
  EXPECT_NE(sut.error().message().find("weights.f32"), std::string::npos);
}

TEST(DatasetOptions, BadCountsAreRejected) {
  DatasetOptions o;
  o.out_dir = "/tmp/never";
  o.sentences_per_identity = 0;
  auto sut = generate_dataset(o);
  ASSERT_FALSE(sut.ok());
  EXPECT_NE(sut.error().message().find("sentences_per_identity = 0"), std::string::npos);
}

}  // namespace
}  // namespace mt::talker
