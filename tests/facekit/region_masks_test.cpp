// Region masks and the lip vertex set, derived from the shared model's blendshapes.
#include "mt/facekit/region_masks.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>

#include "facekit_test_util.h"

namespace mt::facekit {
namespace {

using testing::shared_dir;
using testing::shared_model;
using testing::TempDir;
using testing::write_text;

class RegionMasksShared : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const FaceModel* model = shared_model();
    if (model == nullptr) return;
    auto m = compute_region_masks(*model);
    ASSERT_TRUE(m.ok()) << m.error().to_string();
    masks_ = new RegionMasks(std::move(*m));
  }
  static void TearDownTestSuite() {
    delete masks_;
    masks_ = nullptr;
  }
  void SetUp() override {
    if (masks_ == nullptr) GTEST_SKIP() << "../shared/facekit is absent";
    model_ = shared_model();
  }
  uint32_t lm(std::size_t i) const { return model_->landmarks()[i]; }
  static RegionMasks* masks_;
  const FaceModel* model_ = nullptr;
};
RegionMasks* RegionMasksShared::masks_ = nullptr;

TEST_F(RegionMasksShared, MasksHaveOneWeightPerVertexInTheUnitRange) {
  const RegionMasks& sut = *masks_;

  for (const auto* mask : {&sut.mouth, &sut.eyelids, &sut.upper_face}) {
    ASSERT_EQ(mask->size(), model_->vertex_count());
    for (float w : *mask) ASSERT_TRUE(w >= 0.0f && w <= 1.0f) << w;
  }
}

TEST_F(RegionMasksShared, MouthIsHighAtTheLipsAndZeroAtTheBrows) {
  const RegionMasks& sut = *masks_;

  for (std::size_t i = 48; i < 68; ++i) EXPECT_GT(sut.mouth[lm(i)], 0.9f) << "lip landmark " << i;
  for (std::size_t i = 17; i <= 26; ++i) EXPECT_EQ(sut.mouth[lm(i)], 0.0f) << "brow landmark " << i;
}

TEST_F(RegionMasksShared, EyelidsAreHighAtTheLidsAndZeroAtTheLips) {
  const RegionMasks& sut = *masks_;

  for (std::size_t i : {37, 38, 40, 41, 43, 44, 46, 47})
    EXPECT_GE(sut.eyelids[lm(i)], 0.5f) << "eyelid landmark " << i;
  for (std::size_t i = 48; i < 68; ++i) EXPECT_EQ(sut.eyelids[lm(i)], 0.0f) << "lip landmark " << i;
}

TEST_F(RegionMasksShared, UpperFaceIsHighAtBrowsAndEyesAndZeroAtTheLips) {
  const RegionMasks& sut = *masks_;

  for (std::size_t i = 17; i <= 26; ++i)
    EXPECT_GT(sut.upper_face[lm(i)], 0.9f) << "brow landmark " << i;
  for (std::size_t i : {37, 38, 43, 44}) EXPECT_GT(sut.upper_face[lm(i)], 0.9f) << "eyelid " << i;
  for (std::size_t i = 48; i < 68; ++i)
    EXPECT_EQ(sut.upper_face[lm(i)], 0.0f) << "lip landmark " << i;
  EXPECT_EQ(sut.upper_face[lm(8)], 0.0f) << "chin";
}

TEST_F(RegionMasksShared, LipVerticesHoldTheLipLandmarksSortedAndUnique) {
  const RegionMasks& sut = *masks_;

  for (std::size_t i = 48; i < 68; ++i)
    EXPECT_TRUE(std::binary_search(sut.lip_vertices.begin(), sut.lip_vertices.end(), lm(i))) << i;
  EXPECT_TRUE(std::is_sorted(sut.lip_vertices.begin(), sut.lip_vertices.end()));
  EXPECT_EQ(std::adjacent_find(sut.lip_vertices.begin(), sut.lip_vertices.end()),
            sut.lip_vertices.end());
  EXPECT_GT(sut.lip_vertices.size(), 40u);    // denser than the 20 landmarks
  EXPECT_LT(sut.lip_vertices.size(), 1500u);  // but the lips only (816 on the shared model)
  std::printf("[ masks ] %zu lip vertices\n", sut.lip_vertices.size());
}

TEST_F(RegionMasksShared, LipVerticesLieInTheMouthRegionBelowTheNose) {
  const RegionMasks& sut = *masks_;
  const auto p = model_->neutral();
  const float nose_base_y = p[3 * lm(33) + 1];

  for (uint32_t v : sut.lip_vertices) {
    EXPECT_GT(sut.mouth[v], 0.9f) << "vertex " << v;
    EXPECT_LT(p[3 * v + 1], nose_base_y) << "vertex " << v;
  }
}

TEST_F(RegionMasksShared, JsonRoundTripIsExact) {
  TempDir dir;
  const RegionMasks& want = *masks_;

  ASSERT_TRUE(write_masks_json(dir.file("masks.json"), want).ok());
  const auto sut = read_masks_json(dir.file("masks.json"));

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  ASSERT_EQ(sut->mouth.size(), want.mouth.size());
  EXPECT_EQ(std::memcmp(sut->mouth.data(), want.mouth.data(), want.mouth.size() * 4), 0);
  EXPECT_EQ(std::memcmp(sut->eyelids.data(), want.eyelids.data(), want.eyelids.size() * 4), 0);
  EXPECT_EQ(std::memcmp(sut->upper_face.data(), want.upper_face.data(), want.upper_face.size() * 4),
            0);
  EXPECT_EQ(sut->lip_vertices, want.lip_vertices);
}

TEST(RegionMasksJson, SmallRoundTripKeepsOddFloats) {
  RegionMasks want;
  want.mouth = {0.0f, 1.0f, 0.1f};
  want.eyelids = {1.0f / 3.0f, 0.7f, 1e-7f};
  want.upper_face = {0.5f, 0.0f, 0.99999994f};
  want.lip_vertices = {0, 2};

  const auto sut = masks_from_json(masks_to_json(want));

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(sut->mouth, want.mouth);
  EXPECT_EQ(sut->eyelids, want.eyelids);
  EXPECT_EQ(sut->upper_face, want.upper_face);
  EXPECT_EQ(sut->lip_vertices, want.lip_vertices);
}

TEST(RegionMasksJson, WrongLengthIsCorruptAndNamesTheKey) {
  const std::string text =
      R"({"format": "meshtalk-region-masks", "version": 1, "vertex_count": 3,
          "mouth": [0, 0, 0], "eyelids": [0, 0], "upper_face": [0, 0, 0], "lip_vertices": [1]})";

  const auto sut = masks_from_json(text, "masks.json");

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kCorrupt);
  EXPECT_NE(sut.error().message().find("masks.json: 'eyelids'"), std::string::npos)
      << sut.error().message();
}

TEST(RegionMasksJson, WeightOutsideTheUnitRangeIsCorrupt) {
  const std::string text =
      R"({"format": "meshtalk-region-masks", "version": 1, "vertex_count": 2,
          "mouth": [0, 1.5], "eyelids": [0, 0], "upper_face": [0, 0], "lip_vertices": [1]})";

  const auto sut = masks_from_json(text);

  ASSERT_FALSE(sut.ok());
  EXPECT_NE(sut.error().message().find("mouth[1]"), std::string::npos) << sut.error().message();
}

TEST(RegionMasksJson, LipIndexOutOfRangeIsCorrupt) {
  const std::string text =
      R"({"format": "meshtalk-region-masks", "version": 1, "vertex_count": 2,
          "mouth": [0, 1], "eyelids": [0, 0], "upper_face": [0, 0], "lip_vertices": [2]})";

  const auto sut = masks_from_json(text);

  ASSERT_FALSE(sut.ok());
  EXPECT_NE(sut.error().message().find("lip_vertices[0]"), std::string::npos);
}

TEST(RegionMasksJson, NewerVersionIsNotSupported) {
  const std::string text = R"({"format": "meshtalk-region-masks", "version": 2})";

  const auto sut = masks_from_json(text);

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotSupported);
}

TEST(RegionMasksJson, MissingFileIsNotFound) {
  const auto sut = read_masks_json("/nonexistent/masks.json");

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("/nonexistent/masks.json"), std::string::npos);
}

}  // namespace
}  // namespace mt::facekit
