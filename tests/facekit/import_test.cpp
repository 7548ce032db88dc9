// import_ict_facekit on a tiny ICT-like checkout that the tests write themselves.
#include "mt/facekit/import.h"

#include <gtest/gtest.h>

#include <cstring>
#include <filesystem>

#include "facekit_test_util.h"
#include "mt/facekit/face_model.h"
#include "mt/inference/arkit.h"
#include "mt/mesh/mesh_io.h"

namespace mt::facekit {
namespace {

namespace fs = std::filesystem;
using testing::FakeCheckout;
using testing::read_text;
using testing::TempDir;
using testing::write_fake_checkout;
using testing::write_text;

class ImportFake : public ::testing::Test {
 protected:
  void SetUp() override {
    fake_ = write_fake_checkout(checkout_.path());
    options_.face_vertices = FakeCheckout::kFaceVertices;
    options_.narrow_vertices = FakeCheckout::kNarrowVertices;
    options_.identity_count = FakeCheckout::kIdentities;
    options_.expression_names = fake_.names;
    options_.landmarks = FakeCheckout::landmarks();
  }
  std::string model_file(const std::string& name) const {
    return checkout_.path() + "/FaceXModel/" + name;
  }
  TempDir checkout_, out_;
  FakeCheckout fake_;
  ImportOptions options_;
};

TEST_F(ImportFake, ImportedFolderLoadsWithTheExactOffsets) {
  ASSERT_TRUE(import_ict_facekit(checkout_.path(), out_.path(), options_).ok());

  const auto sut = FaceModel::load(out_.path(), Topology::kFull);

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  ASSERT_EQ(sut->vertex_count(), FakeCheckout::kFaceVertices);
  ASSERT_EQ(sut->identity_count(), FakeCheckout::kIdentities);
  ASSERT_EQ(sut->expression_names(), fake_.names);
  for (uint32_t k = 0; k < FakeCheckout::kIdentities; ++k) {
    const auto want = fake_.expected_offset(fake_.identities[k]);
    const auto got = sut->identity_basis(k);
    ASSERT_EQ(got.size(), want.size());
    EXPECT_EQ(std::memcmp(got.data(), want.data(), want.size() * 4), 0) << "identity " << k;
  }
  for (uint32_t j = 0; j < fake_.names.size(); ++j) {
    const auto want = fake_.expected_offset(fake_.expressions[j]);
    const auto got = sut->expression_basis(j);
    EXPECT_EQ(std::memcmp(got.data(), want.data(), want.size() * 4), 0) << fake_.names[j];
  }
  for (std::size_t i = 0; i < std::size_t{FakeCheckout::kFaceVertices} * 3; ++i)
    ASSERT_EQ(sut->neutral()[i], static_cast<float>(fake_.neutral[i] * 10.0)) << i;
}

TEST_F(ImportFake, KeepsThePolygonsInsideTheFaceAreaNarrowFirst) {
  ASSERT_TRUE(import_ict_facekit(checkout_.path(), out_.path(), options_).ok());

  const auto full = FaceModel::load(out_.path(), Topology::kFull);
  const auto narrow = FaceModel::load(out_.path(), Topology::kNarrow);

  ASSERT_TRUE(full.ok()) << full.error().to_string();
  ASSERT_TRUE(narrow.ok()) << narrow.error().to_string();
  EXPECT_EQ(full->polygon_count(), 11u);  // quads whose 4 vertices are all < 20
  EXPECT_EQ(narrow->polygon_count(), 5u);
  EXPECT_EQ(narrow->vertex_count(), FakeCheckout::kNarrowVertices);
  // The first quad of the grid, 1-based 1 2 8 7, triangulated from its first vertex.
  EXPECT_EQ(std::vector<uint32_t>(full->triangles().begin(), full->triangles().begin() + 6),
            (std::vector<uint32_t>{0, 1, 7, 0, 7, 6}));
}

TEST_F(ImportFake, WritesTheSharedFolderFiles) {
  ASSERT_TRUE(import_ict_facekit(checkout_.path(), out_.path(), options_).ok());

  for (const char* f : {"neutral.obj", "identities.f32", "expressions.f32", "expressions.txt",
                        "manifest.json", "README.md", "LICENSE"})
    EXPECT_TRUE(fs::is_regular_file(out_.file(f))) << f;
  EXPECT_EQ(fs::file_size(out_.file("identities.f32")), 3u * 20 * 3 * 4);
  EXPECT_EQ(read_text(out_.file("expressions.txt")),
            "browDown_L\neyeBlink_L\njawOpen\nmouthClose\n");
  EXPECT_EQ(read_text(out_.file("LICENSE")), "MIT License (fake, for the tests)\n");
  const std::string manifest = read_text(out_.file("manifest.json"));
  for (const char* key : {"\"units\": \"millimetres\"", "\"narrow_face\"", "\"landmarks68\"",
                          "\"shape\"", "\"dtype\": \"float32 little-endian\""})
    EXPECT_NE(manifest.find(key), std::string::npos) << key;
}

TEST_F(ImportFake, ImportedNeutralObjReadsBackThroughOpenMesh) {
  ASSERT_TRUE(import_ict_facekit(checkout_.path(), out_.path(), options_).ok());
  const auto model = FaceModel::load(out_.path(), Topology::kFull);
  ASSERT_TRUE(model.ok());

  const auto sut = mesh::read_mesh(out_.file("neutral.obj"));

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  ASSERT_EQ(sut->positions.size(), model->neutral().size());
  EXPECT_EQ(std::memcmp(sut->positions.data(), model->neutral().data(), sut->positions.size() * 4),
            0);
  EXPECT_EQ(sut->triangles.size(), model->triangles().size());
}

TEST_F(ImportFake, ReportsProgressForEveryFile) {
  std::vector<std::string> seen;
  std::size_t last_total = 0;
  options_.progress = [&](std::size_t done, std::size_t total, const std::string& path) {
    EXPECT_EQ(done, seen.size());
    last_total = total;
    seen.push_back(path);
  };

  ASSERT_TRUE(import_ict_facekit(checkout_.path(), out_.path(), options_).ok());

  EXPECT_EQ(seen.size(), 1u + 3u + 4u);
  EXPECT_EQ(last_total, seen.size());
  EXPECT_NE(seen.front().find("generic_neutral_mesh.obj"), std::string::npos);
}

TEST_F(ImportFake, AcceptsTheFaceXModelFolderItself) {
  EXPECT_TRUE(import_ict_facekit(checkout_.path() + "/FaceXModel", out_.path(), options_).ok());
}

TEST_F(ImportFake, MissingIdentityFileIsNotFoundAndNamed) {
  fs::remove(model_file("identity001.obj"));

  const Status sut = import_ict_facekit(checkout_.path(), out_.path(), options_);

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("identity001.obj"), std::string::npos)
      << sut.error().message();
}

TEST_F(ImportFake, MissingExpressionFileIsNotFoundAndNamed) {
  fs::remove(model_file("jawOpen.obj"));

  const Status sut = import_ict_facekit(checkout_.path(), out_.path(), options_);

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("jawOpen.obj"), std::string::npos);
}

TEST_F(ImportFake, ShapeWithAnotherVertexCountIsRejected) {
  std::vector<double> short_shape(fake_.expressions[3].begin(), fake_.expressions[3].end() - 3);
  testing::write_shape_obj(model_file("mouthClose.obj"), short_shape);

  const Status sut = import_ict_facekit(checkout_.path(), out_.path(), options_);

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.code(), Errc::kCorrupt);
  const std::string& msg = sut.error().message();
  EXPECT_NE(msg.find("mouthClose.obj: 29 vertices"), std::string::npos) << msg;
  EXPECT_NE(msg.find("has 30"), std::string::npos) << msg;
}

TEST_F(ImportFake, NotACheckoutIsNotFound) {
  TempDir empty;

  const Status sut = import_ict_facekit(empty.path(), out_.path(), options_);

  EXPECT_EQ(sut.code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("generic_neutral_mesh.obj"), std::string::npos);
}

TEST_F(ImportFake, FaceAreaLargerThanTheHeadIsRejected) {
  options_.face_vertices = 31;

  const Status sut = import_ict_facekit(checkout_.path(), out_.path(), options_);

  EXPECT_EQ(sut.code(), Errc::kCorrupt);
  EXPECT_NE(sut.error().message().find("31"), std::string::npos);
}

TEST_F(ImportFake, LandmarksOutsideTheNarrowFaceAreRejected) {
  options_.landmarks[60] = FakeCheckout::kNarrowVertices;

  const Status sut = import_ict_facekit(checkout_.path(), out_.path(), options_);

  EXPECT_EQ(sut.code(), Errc::kInvalidArgument);
  EXPECT_NE(sut.error().message().find("landmark 60"), std::string::npos) << sut.error().message();
}

TEST_F(ImportFake, WithoutLandmarksIsRejected) {
  options_.landmarks.clear();

  const Status sut = import_ict_facekit(checkout_.path(), out_.path(), options_);

  EXPECT_EQ(sut.code(), Errc::kInvalidArgument);
  EXPECT_NE(sut.error().message().find("--landmarks"), std::string::npos);
}

TEST(ReadLandmarks, ReadsATextFileOf68Integers) {
  TempDir dir;
  std::string text;
  for (int i = 0; i < 68; ++i) text += std::to_string(i * 2) + (i % 10 == 9 ? ",\n" : " ");
  write_text(dir.file("lm.txt"), text);

  const auto sut = read_landmarks(dir.file("lm.txt"));

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  ASSERT_EQ(sut->size(), 68u);
  EXPECT_EQ((*sut)[67], 134u);
}

TEST(ReadLandmarks, ReadsAManifest) {
  if (testing::shared_dir().empty()) GTEST_SKIP() << "../shared/facekit is absent";

  const auto sut = read_landmarks(testing::shared_dir() + "/manifest.json");

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ((*sut)[51], 0u);
  EXPECT_EQ((*sut)[0], 1225u);
}

TEST(ReadLandmarks, WrongCountOrGarbageIsCorruptAndNamesTheFile) {
  TempDir dir;
  write_text(dir.file("few.txt"), "1 2 3\n");
  write_text(dir.file("bad.txt"), "1 2 x3\n");

  const auto few = read_landmarks(dir.file("few.txt"));
  const auto bad = read_landmarks(dir.file("bad.txt"));

  ASSERT_FALSE(few.ok());
  EXPECT_NE(few.error().message().find("few.txt: 3 landmarks"), std::string::npos);
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message().find("'x3'"), std::string::npos) << bad.error().message();
}

}  // namespace
}  // namespace mt::facekit

namespace mt::facekit {
namespace {

TEST(ArkitNames, AreTheSharedFolderNamesInOrder) {
  if (testing::shared_dir().empty()) GTEST_SKIP() << "../shared/facekit is absent";
  const std::string text = testing::read_text(testing::shared_dir() + "/expressions.txt");

  std::string want;
  for (auto name : inference::kFaceKitShapeNames) want += std::string(name) + "\n";

  EXPECT_EQ(text, want);
}

}  // namespace
}  // namespace mt::facekit
