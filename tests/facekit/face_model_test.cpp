// FaceModel on the shared folder (../shared/facekit; skipped when absent) and on corrupted
// copies of it made in temporary folders.
#include "mt/facekit/face_model.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <random>
#include <set>

#include "facekit_test_util.h"
#include "mt/mesh/mesh_io.h"

namespace mt::facekit {
namespace {

namespace fs = std::filesystem;
using testing::read_text;
using testing::shared_dir;
using testing::shared_model;
using testing::TempDir;
using testing::write_text;

#define REQUIRE_SHARED()                                                     \
  do {                                                                       \
    if (shared_dir().empty()) GTEST_SKIP() << "../shared/facekit is absent"; \
  } while (0)

std::vector<float> random_identity(const FaceModel& model, uint32_t seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> n01(0.0f, 1.0f);
  std::vector<float> c(model.identity_count());
  for (float& x : c) x = n01(rng);
  return c;
}

float y_of(std::span<const float> positions, uint32_t vertex) { return positions[3 * vertex + 1]; }

TEST(FaceModelShared, NarrowTopologyHasTheManifestCounts) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model(Topology::kNarrow);

  EXPECT_EQ(sut->vertex_count(), 6706u);
  EXPECT_EQ(sut->full_vertex_count(), 9409u);
  EXPECT_EQ(sut->polygon_count(), 6560u);
  EXPECT_EQ(sut->triangle_count(), 2u * 6560u);
  EXPECT_EQ(sut->identity_count(), 100u);
  EXPECT_EQ(sut->expression_count(), 53u);
  EXPECT_EQ(sut->neutral().size(), 6706u * 3);
  EXPECT_EQ(sut->identity_basis(99).size(), 6706u * 3);
  EXPECT_EQ(sut->expression_basis(52).size(), 6706u * 3);
}

TEST(FaceModelShared, FullTopologyHasTheManifestCounts) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model(Topology::kFull);

  EXPECT_EQ(sut->vertex_count(), 9409u);
  EXPECT_EQ(sut->polygon_count(), 9230u);
  EXPECT_EQ(sut->triangle_count(), 2u * 9230u);
}

TEST(FaceModelShared, NarrowBasesAreThePrefixOfTheFullOnes) {
  REQUIRE_SHARED();
  const FaceModel* narrow = shared_model(Topology::kNarrow);
  const FaceModel* full = shared_model(Topology::kFull);

  for (uint32_t k : {0u, 57u, 99u}) {
    const auto a = narrow->identity_basis(k), b = full->identity_basis(k);
    EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size_bytes()), 0) << "identity " << k;
  }
  for (uint32_t j : {0u, 26u, 52u}) {
    const auto a = narrow->expression_basis(j), b = full->expression_basis(j);
    EXPECT_EQ(std::memcmp(a.data(), b.data(), a.size_bytes()), 0) << "expression " << j;
  }
}

TEST(FaceModelShared, NeutralWithZeroCoefficientsEqualsNeutralObjBitForBit) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model(Topology::kFull);
  auto obj = mesh::read_mesh(shared_dir() + "/neutral.obj");  // OpenMesh's reading of the file
  ASSERT_TRUE(obj.ok()) << obj.error().to_string();
  ASSERT_EQ(obj->positions.size(), std::size_t{sut->vertex_count()} * 3);
  const std::vector<float> zero_identity(sut->identity_count(), 0.0f);
  const std::vector<float> zero_weights(sut->expression_count(), 0.0f);
  std::vector<float> out(obj->positions.size(), -1.0f);

  ASSERT_TRUE(sut->compose(zero_identity, zero_weights, out).ok());

  EXPECT_EQ(std::memcmp(out.data(), obj->positions.data(), out.size() * sizeof(float)), 0);
  EXPECT_EQ(std::memcmp(sut->neutral().data(), obj->positions.data(), out.size() * sizeof(float)),
            0);
}

TEST(FaceModelShared, NarrowNeutralIsThePrefixOfNeutralObj) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model(Topology::kNarrow);
  auto obj = mesh::read_mesh(shared_dir() + "/neutral.obj");
  ASSERT_TRUE(obj.ok()) << obj.error().to_string();
  std::vector<float> out(std::size_t{sut->vertex_count()} * 3);

  ASSERT_TRUE(sut->compose({}, {}, out).ok());

  EXPECT_EQ(std::memcmp(out.data(), obj->positions.data(), out.size() * sizeof(float)), 0);
}

TEST(FaceModelShared, ComposeEqualsIdentityFaceThenExpressionBitForBit) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model();
  const auto identity = random_identity(*sut, 7);
  std::vector<float> weights(sut->expression_count(), 0.0f);
  weights[*sut->expression_index("jawOpen")] = 0.6f;
  weights[*sut->expression_index("eyeBlink_L")] = 1.0f;
  weights[*sut->expression_index("mouthSmile_R")] = 0.25f;
  const std::size_t n = std::size_t{sut->vertex_count()} * 3;
  std::vector<float> composed(n), face(n), posed(n);

  ASSERT_TRUE(sut->compose(identity, weights, composed).ok());
  ASSERT_TRUE(sut->identity_face(identity, face).ok());
  ASSERT_TRUE(sut->apply_expression(face, weights, posed).ok());

  EXPECT_EQ(std::memcmp(composed.data(), posed.data(), n * sizeof(float)), 0);
  ASSERT_TRUE(sut->apply_expression(face, weights, face).ok());  // in place
  EXPECT_EQ(std::memcmp(composed.data(), face.data(), n * sizeof(float)), 0);
}

TEST(FaceModelShared, ComposeIsLinearInTheWeights) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model();
  const auto identity = random_identity(*sut, 11);
  const uint32_t jaw = *sut->expression_index("jawOpen");
  const std::size_t n = std::size_t{sut->vertex_count()} * 3;
  std::vector<float> face(n), half(n), full(n), w(sut->expression_count(), 0.0f);
  ASSERT_TRUE(sut->identity_face(identity, face).ok());

  w[jaw] = 0.5f;
  ASSERT_TRUE(sut->apply_expression(face, w, half).ok());
  w[jaw] = 1.0f;
  ASSERT_TRUE(sut->apply_expression(face, w, full).ok());

  const auto basis = sut->expression_basis(jaw);
  for (std::size_t i = 0; i < n; ++i) {
    ASSERT_NEAR(full[i] - face[i], basis[i], 1e-3f) << "coordinate " << i;
    ASSERT_NEAR(half[i] - face[i], 0.5f * basis[i], 1e-3f) << "coordinate " << i;
  }
}

TEST(FaceModelShared, JawOpenMovesTheChinAndLowerLipDown) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model();
  const auto identity = random_identity(*sut, 3);
  const auto& lm = sut->landmarks();
  const std::size_t n = std::size_t{sut->vertex_count()} * 3;
  std::vector<float> face(n), open(n), w(sut->expression_count(), 0.0f);
  ASSERT_TRUE(sut->identity_face(identity, face).ok());
  w[*sut->expression_index("jawOpen")] = 1.0f;

  ASSERT_TRUE(sut->apply_expression(face, w, open).ok());

  EXPECT_LT(y_of(open, lm[8]), y_of(face, lm[8]) - 10.0f) << "chin (landmark 8)";
  EXPECT_LT(y_of(open, lm[57]), y_of(face, lm[57]) - 10.0f) << "lower lip (landmark 57)";
  EXPECT_LT(y_of(open, lm[66]), y_of(face, lm[66]) - 10.0f) << "inner lower lip (landmark 66)";
  EXPECT_NEAR(y_of(open, lm[27]), y_of(face, lm[27]), 0.5f) << "nose bridge stays";
}

TEST(FaceModelShared, IdentityCoefficientsChangeTheFace) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model();
  const std::size_t n = std::size_t{sut->vertex_count()} * 3;
  std::vector<float> face(n);

  ASSERT_TRUE(sut->identity_face(random_identity(*sut, 5), face).ok());

  double max_move = 0.0;
  for (std::size_t i = 0; i < n; ++i)
    max_move = std::max(max_move, double(std::fabs(face[i] - sut->neutral()[i])));
  EXPECT_GT(max_move, 1.0);    // mm
  EXPECT_LT(max_move, 100.0);  // still a face
}

TEST(FaceModelShared, ComposeRejectsWrongSizesAndLeavesOutputUntouched) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model();
  std::vector<float> out(std::size_t{sut->vertex_count()} * 3, 42.0f);
  const std::vector<float> short_weights(52, 0.0f), identity(100, 0.0f);

  const Status st = sut->compose(identity, short_weights, out);

  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.code(), Errc::kInvalidArgument);
  EXPECT_NE(st.error().message().find("52"), std::string::npos) << st.error().message();
  EXPECT_EQ(out[0], 42.0f);
  std::vector<float> small_out(30);
  EXPECT_EQ(sut->compose({}, {}, small_out).code(), Errc::kInvalidArgument);
}

TEST(FaceModelShared, TrianglesAreInRangeNonDegenerateAndConsistentlyOriented) {
  REQUIRE_SHARED();
  for (Topology topology : {Topology::kNarrow, Topology::kFull}) {
    const FaceModel* sut = shared_model(topology);
    const auto tri = sut->triangles();
    const auto p = sut->neutral();
    std::set<std::pair<uint32_t, uint32_t>> directed;
    for (std::size_t t = 0; t < tri.size(); t += 3) {
      const uint32_t a = tri[t], b = tri[t + 1], c = tri[t + 2];
      ASSERT_LT(std::max({a, b, c}), sut->vertex_count());
      ASSERT_TRUE(a != b && b != c && a != c) << "triangle " << t / 3;
      float e1[3], e2[3];
      for (int k = 0; k < 3; ++k) {
        e1[k] = p[3 * b + k] - p[3 * a + k];
        e2[k] = p[3 * c + k] - p[3 * a + k];
      }
      const float nx = e1[1] * e2[2] - e1[2] * e2[1], ny = e1[2] * e2[0] - e1[0] * e2[2],
                  nz = e1[0] * e2[1] - e1[1] * e2[0];
      ASSERT_GT(std::sqrt(nx * nx + ny * ny + nz * nz), 1e-6f) << "zero-area triangle " << t / 3;
      // A consistently oriented surface uses each directed edge once.
      for (auto e : {std::pair{a, b}, std::pair{b, c}, std::pair{c, a}})
        ASSERT_TRUE(directed.insert(e).second) << "edge " << e.first << "→" << e.second << " twice";
    }
  }
}

TEST(FaceModelShared, TrianglesFaceOutwardAtTheNoseTip) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model();
  const uint32_t nose_tip = sut->landmarks()[30];
  const auto tri = sut->triangles();
  const auto p = sut->neutral();
  int around = 0;

  for (std::size_t t = 0; t < tri.size(); t += 3) {
    if (tri[t] != nose_tip && tri[t + 1] != nose_tip && tri[t + 2] != nose_tip) continue;
    const uint32_t a = tri[t], b = tri[t + 1], c = tri[t + 2];
    const float e1x = p[3 * b] - p[3 * a], e1y = p[3 * b + 1] - p[3 * a + 1];
    const float e2x = p[3 * c] - p[3 * a], e2y = p[3 * c + 1] - p[3 * a + 1];
    EXPECT_GT(e1x * e2y - e1y * e2x, 0.0f) << "normal z of triangle " << t / 3;
    ++around;
  }
  EXPECT_GE(around, 4);
}

TEST(FaceModelShared, CoordinateFrameIsXLeftYUpZForward) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model();
  const auto& lm = sut->landmarks();
  const auto p = sut->neutral();
  const auto at = [&](std::size_t landmark, int axis) { return p[3 * lm[landmark] + axis]; };

  EXPECT_GT(at(45, 0), 0.0f);               // the subject's left eye corner is at +x
  EXPECT_LT(at(36, 0), 0.0f);               // the right one at -x
  EXPECT_GT(at(27, 1), at(8, 1) + 50.0f);   // nose bridge above the chin: +y up
  EXPECT_GT(at(30, 2), at(36, 2) + 20.0f);  // nose tip in front of the eye corners: +z forward
}

TEST(FaceModelShared, EyeBlinkLeftActsOnThePlusXSide) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model();
  const auto d = sut->expression_basis(*sut->expression_index("eyeBlink_L"));
  const auto& lm = sut->landmarks();

  EXPECT_LT(d[3 * lm[43] + 1], -3.0f);          // left upper lid (landmark 43) moves down
  EXPECT_NEAR(d[3 * lm[37] + 1], 0.0f, 0.01f);  // right upper lid stays
}

TEST(FaceModelShared, ExpressionIndexFindsNamesAndNamesTheUnknownOne) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model();

  const auto jaw = sut->expression_index("jawOpen");
  const auto bad = sut->expression_index("jawClose");

  ASSERT_TRUE(jaw.ok());
  EXPECT_EQ(sut->expression_names()[*jaw], "jawOpen");
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().code(), Errc::kNotFound);
  EXPECT_NE(bad.error().message().find("jawClose"), std::string::npos);
}

TEST(FaceModelShared, LandmarksAreTheManifestOnes) {
  REQUIRE_SHARED();
  const FaceModel* sut = shared_model();

  EXPECT_EQ(sut->landmarks()[0], 1225u);
  EXPECT_EQ(sut->landmarks()[51], 0u);
  EXPECT_EQ(sut->landmarks()[67], 5966u);
  for (uint32_t i : sut->landmarks()) EXPECT_LT(i, sut->vertex_count());
}

TEST(FaceModelShared, ReportsLoadAndComposeTimes) {
  REQUIRE_SHARED();
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  auto sut = FaceModel::load(shared_dir(), Topology::kNarrow);
  const auto t1 = Clock::now();
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  const auto identity = random_identity(*sut, 1);
  std::vector<float> dense(sut->expression_count()), sparse(sut->expression_count(), 0.0f);
  for (std::size_t j = 0; j < dense.size(); ++j) dense[j] = 0.01f * float(j % 7 + 1);
  for (std::size_t j = 0; j < sparse.size(); j += 6) sparse[j] = 0.3f;
  const std::size_t n = std::size_t{sut->vertex_count()} * 3;
  std::vector<float> face(n), out(n);
  ASSERT_TRUE(sut->identity_face(identity, face).ok());
  const auto per_call_us = [&](auto&& call) {
    constexpr int kReps = 200;
    const auto b = Clock::now();
    for (int i = 0; i < kReps; ++i) call();
    return std::chrono::duration<double, std::micro>(Clock::now() - b).count() / kReps;
  };

  const double compose_all = per_call_us([&] { (void)sut->compose(identity, dense, out); });
  const double apply_dense = per_call_us([&] { (void)sut->apply_expression(face, dense, out); });
  const double apply_sparse = per_call_us([&] { (void)sut->apply_expression(face, sparse, out); });

  const double load_ms = std::chrono::duration<double, std::milli>(t1 - t0).count();
  std::printf(
      "[ timing ] load (narrow): %.1f ms; per frame, V=%u: compose(100 identity, 53 "
      "weights) %.0f us, apply_expression(53 weights) %.0f us, apply_expression(9 of "
      "53) %.0f us\n",
      load_ms, sut->vertex_count(), compose_all, apply_dense, apply_sparse);
  RecordProperty("load_ms", std::to_string(load_ms));
  RecordProperty("compose_us", std::to_string(compose_all));
  RecordProperty("apply_expression_us", std::to_string(apply_dense));
}

// --- validation on corrupted copies -------------------------------------------------------

// A copy of the shared folder: small files copied, the two big .f32 files symlinked.
class CorruptedCopy : public ::testing::Test {
 protected:
  void SetUp() override {
    if (shared_dir().empty()) GTEST_SKIP() << "../shared/facekit is absent";
    for (const char* f : {"manifest.json", "neutral.obj", "expressions.txt"})
      fs::copy_file(shared_dir() + "/" + f, dir_.file(f));
    for (const char* f : {"identities.f32", "expressions.f32"})
      fs::create_symlink(shared_dir() + "/" + f, dir_.file(f));
  }
  void replace_in(const std::string& file, const std::string& from, const std::string& to) {
    std::string text = read_text(dir_.file(file));
    const auto at = text.find(from);
    ASSERT_NE(at, std::string::npos) << from;
    text.replace(at, from.size(), to);
    write_text(dir_.file(file), text);
  }
  void expect_error(Errc code, std::initializer_list<const char*> mentions,
                    Topology topology = Topology::kNarrow) {
    const auto sut = FaceModel::load(dir_.path(), topology);
    ASSERT_FALSE(sut.ok());
    EXPECT_EQ(sut.error().code(), code) << sut.error().to_string();
    for (const char* m : mentions)
      EXPECT_NE(sut.error().message().find(m), std::string::npos)
          << "'" << m << "' not in: " << sut.error().message();
  }
  TempDir dir_;
};

TEST_F(CorruptedCopy, AnUnchangedCopyLoads) {
  const auto sut = FaceModel::load(dir_.path());

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ(sut->vertex_count(), 6706u);
}

TEST_F(CorruptedCopy, TruncatedIdentitiesIsCorruptAndNamesTheFileAndSizes) {
  fs::remove(dir_.file("identities.f32"));
  write_text(dir_.file("identities.f32"),
             read_text(shared_dir() + "/identities.f32").substr(0, 1000));

  expect_error(Errc::kCorrupt, {"identities.f32", "1000 bytes", "11290800"});
}

TEST_F(CorruptedCopy, MissingExpressionsFileIsNotFound) {
  fs::remove(dir_.file("expressions.f32"));

  expect_error(Errc::kNotFound, {"expressions.f32"});
}

TEST_F(CorruptedCopy, PolygonCountDisagreeingWithNeutralObjIsCorrupt) {
  replace_in("manifest.json", "\"polygons\": 9230", "\"polygons\": 9231");

  expect_error(Errc::kCorrupt, {"neutral.obj", "9230", "9231"});
}

TEST_F(CorruptedCopy, VertexCountDisagreeingWithTheShapesIsCorrupt) {
  replace_in("manifest.json", "\"vertices\": 9409", "\"vertices\": 9408");

  expect_error(Errc::kCorrupt, {"manifest.json", "identities.shape", "9408"});
}

TEST_F(CorruptedCopy, NarrowPolygonCountDisagreeingWithTheMeshIsCorrupt) {
  replace_in("manifest.json", "\"polygons\": 6560", "\"polygons\": 6561");

  expect_error(Errc::kCorrupt, {"neutral.obj", "6560", "6561"});
}

TEST_F(CorruptedCopy, MissingExpressionNameIsCorruptAndCountsThem) {
  std::string names = read_text(dir_.file("expressions.txt"));
  names.erase(0, names.find('\n') + 1);
  write_text(dir_.file("expressions.txt"), names);

  expect_error(Errc::kCorrupt, {"expressions.txt", "52", "53"});
}

TEST_F(CorruptedCopy, DuplicateExpressionNameIsCorrupt) {
  replace_in("expressions.txt", "browDown_R", "browDown_L");

  expect_error(Errc::kCorrupt, {"expressions.txt", "duplicate", "browDown_L"});
}

TEST_F(CorruptedCopy, LandmarkOutOfRangeIsCorruptAndNamesTheIndex) {
  replace_in("manifest.json", "5966", "9999");

  expect_error(Errc::kCorrupt, {"landmarks68.indices[67]", "9999"}, Topology::kFull);
}

TEST_F(CorruptedCopy, LandmarkOutsideTheNarrowFaceFailsOnlyForNarrow) {
  replace_in("manifest.json", "5966", "7000");

  expect_error(Errc::kCorrupt, {"landmarks68.indices[67]", "7000", "6706"}, Topology::kNarrow);
  EXPECT_TRUE(FaceModel::load(dir_.path(), Topology::kFull).ok());
}

TEST_F(CorruptedCopy, WrongUnitsAreNotSupported) {
  replace_in("manifest.json", "\"millimetres\"", "\"centimetres\"");

  expect_error(Errc::kNotSupported, {"units", "centimetres"});
}

TEST_F(CorruptedCopy, MalformedManifestIsCorrupt) {
  write_text(dir_.file("manifest.json"), "{\"vertices\": ");

  expect_error(Errc::kCorrupt, {"manifest.json", "JSON"});
}

TEST_F(CorruptedCopy, FaceIndexBeyondTheVerticesIsCorruptAndNamesTheLine) {
  replace_in("neutral.obj", "f 874 12 871 873", "f 874 12 871 9410");

  expect_error(Errc::kCorrupt, {"neutral.obj", "9410", "9409"});
}

TEST_F(CorruptedCopy, BadCoordinateIsCorruptAndNamesTheLine) {
  replace_in("neutral.obj", "v 0.00000 -21.23880 116.25100", "v 0.00000 -21.2x3880 116.25100");

  expect_error(Errc::kCorrupt, {"neutral.obj:3", "-21.2x3880"});
}

TEST(FaceModelLoad, MissingFolderIsNotFound) {
  const auto sut = FaceModel::load("/nonexistent/facekit");

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("/nonexistent/facekit/manifest.json"), std::string::npos);
}

TEST(FaceModelLoad, ParseTopologyAcceptsItsNames) {
  EXPECT_EQ(*parse_topology("narrow"), Topology::kNarrow);
  EXPECT_EQ(*parse_topology("full"), Topology::kFull);
  EXPECT_EQ(parse_topology("wide").error().code(), Errc::kInvalidArgument);
  EXPECT_STREQ(topology_name(Topology::kFull), "full");
}

}  // namespace
}  // namespace mt::facekit
