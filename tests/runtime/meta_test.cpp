// meta.json validation without a model file (mt::model_meta, no libtorch): a meta.json is
// input this runtime did not write, so every count is bounded and every refusal names the
// key, its value and the allowed range (issue 21, items 3 and 6).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "mt/inference/model.h"

namespace mt::inference {
namespace {

using ::testing::HasSubstr;
using nlohmann::json;

// A small valid meta.json: the runtime's mel settings, 4 vertices, 10 look-ahead frames.
json valid_meta() {
  json j;
  j["format_version"] = kModelFormatVersion;
  j["model"] = "meshtalk";
  j["sample_rate"] = 16000;
  j["fps"] = 30;
  j["mel"] = json::parse(MelSettings{}.to_json());
  j["lookahead_ms"] = 100;  // 10 frames of hop 160 at 16 kHz
  j["context_ms"] = 500;
  j["audio"] = {{"code_size", 32}, {"lookahead_frames", 10}, {"window_frames", 61}};
  j["heads"] = 4;
  j["classes"] = 16;
  j["vertex_count"] = 4;
  j["topology"] = {{"vertex_count", 4},
                   {"triangle_count", 2},
                   {"triangles_sha256", std::string(64, 'a')}};
  j["masks"] = {{"mouth", std::vector<float>(4, 0.5f)},
                {"eyelids", std::vector<float>(4, 0.0f)},
                {"upper_face", std::vector<float>(4, 1.0f)}};
  j["lip_vertices"] = std::vector<int>{0, 1};
  j["quantized"] = false;
  return j;
}

std::string refusal(const json& j) {
  auto sut = parse_model_meta(j.dump(), "m.pt");
  if (sut.ok()) return "(accepted)";
  EXPECT_EQ(sut.error().code(), Errc::kBadFormat);
  return sut.error().message();
}

TEST(ModelMetaBounds, TheValidMetaIsAccepted) {
  auto sut = parse_model_meta(valid_meta().dump(), "m.pt");
  ASSERT_TRUE(sut.ok()) << sut.error().message();
  EXPECT_EQ(sut->lookahead_frames, 10);
  EXPECT_EQ(sut->window_frames, 61);
  EXPECT_EQ(sut->vertex_count, 4u);
  EXPECT_EQ(sut->lip_vertices, (std::vector<uint32_t>{0, 1}));
}

// 3355444 · 160 · 1000 wraps in int to 128000 = 8 · 16000: the check used to pass, and the
// runtime then span on a look-ahead of 9 hours.
TEST(ModelMetaBounds, ALookaheadWhoseProductOverflowsIntIsRefused) {
  auto j = valid_meta();
  j["audio"]["lookahead_frames"] = 3355444;
  j["lookahead_ms"] = 8;
  j["audio"]["window_frames"] = 3355500;
  EXPECT_THAT(refusal(j),
              HasSubstr("m.pt: meta.json: audio.lookahead_frames 3355444 is out of range [0, 1000]"));
}

TEST(ModelMetaBounds, ALookaheadThatDoesNotMatchItsMillisecondsIsRefused) {
  auto j = valid_meta();
  j["lookahead_ms"] = 90;
  EXPECT_THAT(refusal(j), HasSubstr("audio.lookahead_frames 10 does not match lookahead_ms 90"));
}

// window_frames = 2e9 made `meshtalk bench` abort on bad_alloc.
TEST(ModelMetaBounds, AHugeWindowIsRefusedNamingTheRange) {
  auto j = valid_meta();
  j["audio"]["window_frames"] = 2000000000;
  EXPECT_THAT(refusal(j), HasSubstr("audio.window_frames 2000000000 is out of range [11, 10000]"));
  j["audio"]["window_frames"] = 2e9;
  EXPECT_THAT(refusal(j), HasSubstr("audio.window_frames 2000000000.0 is out of range [11, 10000]"));
  j["audio"]["window_frames"] = 10;
  EXPECT_THAT(refusal(j), HasSubstr("audio.window_frames 10 is out of range [11, 10000]"));
}

// get<int>() truncated 4294967357 to 61 and accepted it.
TEST(ModelMetaBounds, ANumberBeyondIntIsRefusedNotTruncated) {
  auto j = valid_meta();
  j["audio"]["window_frames"] = 4294967357LL;  // 2^32 + 61
  EXPECT_THAT(refusal(j), HasSubstr("audio.window_frames 4294967357 is out of range"));
  j = valid_meta();
  j["vertex_count"] = 18446744073709551615ULL;
  EXPECT_THAT(refusal(j), HasSubstr("vertex_count 18446744073709551615 is out of range"));
  j = valid_meta();
  j["heads"] = 4.5;
  EXPECT_THAT(refusal(j), HasSubstr("heads 4.5 is not a whole number"));
}

TEST(ModelMetaBounds, EveryCountOutOfItsRangeIsRefusedNamingKeyAndRange) {
  struct Case {
    const char* key;
    const char* sub;  // "" for the top level
    json value;
    const char* expected;
  };
  const std::vector<Case> cases = {
      {"fps", "", 0, "fps 0 is out of range [1, 240]"},
      {"lookahead_ms", "", -1, "lookahead_ms -1 is out of range [0, 10000]"},
      {"context_ms", "", 1000000, "context_ms 1000000 is out of range [0, 60000]"},
      {"code_size", "audio", 0, "audio.code_size 0 is out of range [1, 65536]"},
      {"lookahead_frames", "audio", -1, "audio.lookahead_frames -1 is out of range [0, 1000]"},
      {"heads", "", 0, "heads 0 is out of range [1, 1024]"},
      {"heads", "", 5000, "heads 5000 is out of range [1, 1024]"},
      {"classes", "", 1, "classes 1 is out of range [2, 65536]"},
      {"classes", "", 100000, "classes 100000 is out of range [2, 65536]"},
      {"vertex_count", "", 0, "vertex_count 0 is out of range [1, 16777216]"},
      {"vertex_count", "", 100000000, "vertex_count 100000000 is out of range [1, 16777216]"},
      {"triangle_count", "topology", 0, "topology.triangle_count 0 is out of range [1, 67108864]"},
      {"hop", "mel", 0, "mel.hop 0 is out of range [1, 16000]"},
      {"hop", "mel", 2000000000, "mel.hop 2000000000 is out of range [1, 16000]"},
      {"n_mels", "mel", 2000000000, "mel.n_mels 2000000000 is out of range [1, 1024]"},
      {"n_fft", "mel", 1 << 30, "mel.n_fft 1073741824 is out of range [2, 1048576]"},
      {"win_length", "mel", -2, "mel.win_length -2 is out of range [2, 1048576]"},
  };
  for (const auto& c : cases) {
    auto j = valid_meta();
    json& obj = c.sub[0] ? j[c.sub] : j;
    obj[c.key] = c.value;
    EXPECT_THAT(refusal(j), HasSubstr(c.expected)) << c.key << " = " << c.value.dump();
  }
}

TEST(ModelMetaBounds, MaskWeightsOutsideZeroToOneAreRefused) {
  auto j = valid_meta();
  j["masks"]["mouth"][2] = 1e39;  // beyond float: it became inf
  EXPECT_THAT(refusal(j), HasSubstr("masks.mouth[2] 1e+39 is out of range [0, 1]"));
  j = valid_meta();
  j["masks"]["eyelids"][0] = -0.5;
  EXPECT_THAT(refusal(j), HasSubstr("masks.eyelids[0] -0.5 is out of range [0, 1]"));
}

TEST(ModelMetaBounds, LipVerticesOutsideTheMeshAreRefusedNotWrapped) {
  auto j = valid_meta();
  j["lip_vertices"] = {0, 4294967297LL};  // 2^32 + 1 used to become vertex 1
  EXPECT_THAT(refusal(j), HasSubstr("lip_vertices[1] 4294967297 is out of range [0, 3]"));
  j["lip_vertices"] = {0, -1};
  EXPECT_THAT(refusal(j), HasSubstr("lip_vertices[1] -1 is out of range [0, 3]"));
}

}  // namespace
}  // namespace mt::inference
