// The blendshape solver (mt/inference/blendshapes.h) and the ARKit mapping (arkit.h): the file
// round trip and its refusals, exact recovery on a small synthetic basis, the bounds, and the
// round trip on the talker's data (the tiny dataset's test split on the face model) with
// issue 20's goals.
#include "mt/inference/blendshapes.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>

#include "mt/facekit/face_model.h"
#include "mt/facekit/region_masks.h"
#include "mt/inference/arkit.h"
#include "mt/inference/model.h"

namespace mt::inference {
namespace {

const std::string kModels = MT_TEST_MODELS;

class TempDir {
 public:
  TempDir() {
    path_ = std::filesystem::temp_directory_path() /
            ("blendshapes_test_" + std::to_string(::getpid()) + "_" + std::to_string(counter_++));
    std::filesystem::create_directories(path_);
  }
  ~TempDir() { std::filesystem::remove_all(path_); }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  static inline int counter_ = 0;
  std::filesystem::path path_;
};

// K random shapes on V vertices, each moving a random patch of them.
ExpressionBasis random_basis(uint32_t k, uint32_t v, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> n(0.0f, 1.0f);
  ExpressionBasis b;
  b.vertex_count = v;
  for (uint32_t j = 0; j < k; ++j) {
    b.names.push_back("shape" + std::to_string(j));
    const uint32_t from = static_cast<uint32_t>(rng() % (v / 2));
    for (uint32_t i = 0; i < v * 3; ++i)
      b.offsets.push_back(i / 3 >= from && i / 3 < from + v / 2 ? n(rng) : 0.0f);
  }
  return b;
}

std::vector<float> compose(const ExpressionBasis& b, std::span<const float> templ,
                           std::span<const float> w) {
  std::vector<float> out(templ.begin(), templ.end());
  for (uint32_t j = 0; j < b.count(); ++j) {
    const auto e = b.shape(j);
    for (std::size_t i = 0; i < out.size(); ++i) out[i] += w[j] * e[i];
  }
  return out;
}

TEST(ExpressionBasisFile, ReadsBackWhatWasWritten) {
  TempDir dir;
  const ExpressionBasis b = random_basis(4, 30, 1);
  ASSERT_TRUE(write_expression_basis(dir.file("e.bin"), b, "test").ok());
  auto r = read_expression_basis(dir.file("e.bin"));
  ASSERT_TRUE(r.ok()) << r.error().message();
  EXPECT_EQ(r->names, b.names);
  EXPECT_EQ(r->vertex_count, 30u);
  EXPECT_EQ(r->offsets, b.offsets);
}

TEST(ExpressionBasisFile, AModelFileAGarbageFileAndAnAlteredFileAreRefusedNamingTheFile) {
  TempDir dir;
  auto model = read_expression_basis(kModels + "/model_int8.mtd");
  ASSERT_FALSE(model.ok());
  EXPECT_EQ(model.error().code(), Errc::kBadFormat);
  EXPECT_NE(model.error().message().find("not an expression-basis file"), std::string::npos);

  std::ofstream(dir.file("garbage.bin")) << "not a file of ours at all";
  auto garbage = read_expression_basis(dir.file("garbage.bin"));
  ASSERT_FALSE(garbage.ok());
  EXPECT_NE(garbage.error().message().find(dir.file("garbage.bin")), std::string::npos);

  ASSERT_TRUE(write_expression_basis(dir.file("e.bin"), random_basis(3, 20, 2), "t").ok());
  {
    std::fstream f(dir.file("e.bin"), std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(-40, std::ios::end);
    f.put('\x7f');
  }
  auto altered = read_expression_basis(dir.file("e.bin"));
  ASSERT_FALSE(altered.ok());
  EXPECT_EQ(altered.error().code(), Errc::kCorrupt);

  // And the other way round: a model loader refuses the shapes as what they are.
  ASSERT_TRUE(write_expression_basis(dir.file("shapes.bin"), random_basis(3, 20, 2), "t").ok());
  auto as_model = Model::load(dir.file("shapes.bin"));
  ASSERT_FALSE(as_model.ok());
  EXPECT_NE(as_model.error().message().find("expression shapes (expressions.bin"),
            std::string::npos)
      << as_model.error().message();

  EXPECT_FALSE(is_expression_basis_meta(R"({"kind": 5})"));  // refused, never thrown
  EXPECT_FALSE(is_expression_basis_meta(R"([1, 2])"));
  EXPECT_FALSE(is_expression_basis_meta("not json"));
  EXPECT_TRUE(is_expression_basis_meta(R"({"kind": "expression-basis"})"));

  auto missing = read_expression_basis(dir.file("none.bin"));
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().code(), Errc::kNotFound);
}

TEST(BlendshapeSolver, RecoversWeightsInsideTheBoxExactly) {
  const ExpressionBasis b = random_basis(8, 120, 3);
  std::vector<float> templ(360);
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (float& x : templ) x = 10.0f * u(rng);
  for (uint32_t max_vertices : {0u, 40u}) {
    auto s = BlendshapeSolver::create(b, templ, {.max_vertices = max_vertices, .max_sweeps = 500});
    ASSERT_TRUE(s.ok()) << s.error().message();
    if (max_vertices != 0) {
      EXPECT_EQ(s->solve_vertices().size(), 40u);
      EXPECT_TRUE(std::is_sorted(s->solve_vertices().begin(), s->solve_vertices().end()));
    }
    for (int frame = 0; frame < 5; ++frame) {
      std::vector<float> w(8);
      for (float& x : w) x = u(rng) < 0.3f ? 0.0f : u(rng);  // some at the bound 0
      const std::vector<float> mesh = compose(b, templ, w);
      std::vector<float> got(8);
      ASSERT_TRUE(s->solve(mesh, got).ok());
      for (int j = 0; j < 8; ++j) EXPECT_NEAR(got[j], w[j], 1e-3) << "shape " << j;
    }
  }
}

TEST(BlendshapeSolver, WeightsBeyondTheBoxAreBoundedAndTheRestStillFit) {
  // Orthogonal shapes: the bounded optimum clamps each weight on its own.
  ExpressionBasis b;
  b.vertex_count = 3;
  b.names = {"a", "b", "c"};
  b.offsets = {1, 0, 0, 0, 0, 0, 0, 0, 0,   // a moves vertex 0 in x
               0, 0, 0, 0, 2, 0, 0, 0, 0,   // b moves vertex 1 in y
               0, 0, 0, 0, 0, 0, 0, 0, 3};  // c moves vertex 2 in z
  const std::vector<float> templ(9, 1.0f);
  auto s = BlendshapeSolver::create(b, templ);
  ASSERT_TRUE(s.ok()) << s.error().message();
  const std::vector<float> mesh = compose(b, templ, std::vector<float>{1.7f, -0.4f, 0.25f});
  std::vector<float> w(3);
  ASSERT_TRUE(s->solve(mesh, w).ok());
  EXPECT_FLOAT_EQ(w[0], 1.0f);
  EXPECT_FLOAT_EQ(w[1], 0.0f);
  EXPECT_NEAR(w[2], 0.25f, 1e-6);
  std::vector<float> back(9);
  ASSERT_TRUE(s->recompose(w, back).ok());
  EXPECT_NEAR(back[8], 1.75f, 1e-6);
}

TEST(BlendshapeSolver, SmoothingLowPassesTheWeightsAndResetForgetsThem) {
  ExpressionBasis b;
  b.vertex_count = 1;
  b.names = {"a"};
  b.offsets = {1, 0, 0};
  const std::vector<float> templ(3, 0.0f);
  auto s = BlendshapeSolver::create(b, templ, {.smoothing = 0.5f});
  ASSERT_TRUE(s.ok());
  std::vector<float> w(1);
  ASSERT_TRUE(s->solve(std::vector<float>{0.8f, 0, 0}, w).ok());
  EXPECT_NEAR(w[0], 0.8f, 1e-6);  // the first frame is taken as it is
  ASSERT_TRUE(s->solve(std::vector<float>{0.0f, 0, 0}, w).ok());
  EXPECT_NEAR(w[0], 0.4f, 1e-6);
  s->reset();
  ASSERT_TRUE(s->solve(std::vector<float>{0.2f, 0, 0}, w).ok());
  EXPECT_NEAR(w[0], 0.2f, 1e-6);
}

TEST(BlendshapeSolver, BadInputIsRefusedWithTheReason) {
  const ExpressionBasis b = random_basis(3, 10, 5);
  const std::vector<float> templ(30, 0.0f);
  auto wrong_template = BlendshapeSolver::create(b, std::vector<float>(27, 0.0f));
  ASSERT_FALSE(wrong_template.ok());
  EXPECT_NE(wrong_template.error().message().find("9 vertices"), std::string::npos);
  EXPECT_FALSE(BlendshapeSolver::create(b, templ, {.smoothing = 1.0f}).ok());
  ExpressionBasis still = b;
  std::fill(still.offsets.begin() + 30, still.offsets.begin() + 60, 0.0f);
  auto degenerate = BlendshapeSolver::create(still, templ);
  ASSERT_FALSE(degenerate.ok());
  EXPECT_NE(degenerate.error().message().find("shape1 moves no vertex"), std::string::npos);

  auto s = BlendshapeSolver::create(b, templ);
  ASSERT_TRUE(s.ok());
  std::vector<float> w(3, 7.0f);
  EXPECT_FALSE(s->solve(std::vector<float>(27, 0.0f), w).ok());
  std::vector<float> nan_mesh(30, std::nanf(""));
  EXPECT_FALSE(s->solve(nan_mesh, w).ok());
  for (float x : w) EXPECT_EQ(x, 0.0f);  // no previous frame: zeros, never NaN
}

TEST(ArkitMapping, FiftyTwoFromTheFaceModelsFiftyThree) {
  const std::vector<std::string> names(kFaceKitShapeNames.begin(), kFaceKitShapeNames.end());
  auto m = ArkitMapping::create(names);
  ASSERT_TRUE(m.ok()) << m.error().message();
  std::vector<float> w(53);
  for (std::size_t j = 0; j < w.size(); ++j) w[j] = static_cast<float>(j) / 100.0f;
  std::vector<float> a(52, -1.0f);
  m->map(w, a);
  auto at = [&](const char* arkit) {
    const auto it = std::find_if(kArkitShapeNames.begin(), kArkitShapeNames.end(),
                                 [&](const char* n) { return std::string(n) == arkit; });
    return a[static_cast<std::size_t>(it - kArkitShapeNames.begin())];
  };
  auto of = [&](const char* facekit) {
    const auto it = std::find(names.begin(), names.end(), facekit);
    return w[static_cast<std::size_t>(it - names.begin())];
  };
  EXPECT_FLOAT_EQ(at("eyeBlinkLeft"), of("eyeBlink_L"));
  EXPECT_FLOAT_EQ(at("mouthSmileRight"), of("mouthSmile_R"));
  EXPECT_FLOAT_EQ(at("jawOpen"), of("jawOpen"));
  EXPECT_FLOAT_EQ(at("browInnerUp"), 0.5f * (of("browInnerUp_L") + of("browInnerUp_R")));
  EXPECT_FLOAT_EQ(at("cheekPuff"), 0.5f * (of("cheekPuff_L") + of("cheekPuff_R")));
  EXPECT_EQ(at("tongueOut"), 0.0f);
  for (float x : a) EXPECT_GE(x, 0.0f);  // every one written

  auto lacking = ArkitMapping::create({"jawOpen"});
  ASSERT_FALSE(lacking.ok());
  EXPECT_NE(lacking.error().message().find("eyeBlinkLeft"), std::string::npos);
}

// The talker's test split on the face model: the weights that made each mesh come back.
TEST(BlendshapeSolver, TalkerRoundTripMeetsTheGoals) {
  auto dir = facekit::find_facekit_dir("");
  ASSERT_TRUE(dir.ok()) << dir.error().message();
  auto model = facekit::FaceModel::load(*dir);
  ASSERT_TRUE(model.ok()) << model.error().message();
  const std::vector<std::string> names = model->expression_names();
  EXPECT_EQ(names, std::vector<std::string>(kFaceKitShapeNames.begin(), kFaceKitShapeNames.end()));
  ExpressionBasis basis;
  basis.names = names;
  basis.vertex_count = model->vertex_count();
  for (uint32_t j = 0; j < model->expression_count(); ++j) {
    const auto e = model->expression_basis(j);
    basis.offsets.insert(basis.offsets.end(), e.begin(), e.end());
  }
  auto masks = facekit::read_masks_json(kModels + "/dataset/masks.json");
  ASSERT_TRUE(masks.ok()) << masks.error().message();
  const uint32_t v = model->vertex_count(), k = model->expression_count();

  double weight_error = 0, vertex_error = 0, lip_error = 0;
  int64_t frames = 0;
  for (const auto& seq : std::filesystem::directory_iterator(kModels + "/dataset/test")) {
    std::ifstream meta_in(seq.path() / "meta.json");
    const nlohmann::json meta = nlohmann::json::parse(meta_in);
    const std::vector<float> identity = meta.at("identity").get<std::vector<float>>();
    std::ifstream w_in(seq.path() / "weights.f32", std::ios::binary);
    const auto bytes = std::filesystem::file_size(seq.path() / "weights.f32");
    std::vector<float> weights(bytes / 4);
    w_in.read(reinterpret_cast<char*>(weights.data()), static_cast<std::streamsize>(bytes));
    ASSERT_EQ(weights.size() % k, 0u);
    std::vector<float> templ(std::size_t{v} * 3);
    ASSERT_TRUE(model->identity_face(identity, templ).ok());
    auto solver = BlendshapeSolver::create(basis, templ);
    ASSERT_TRUE(solver.ok()) << solver.error().message();
    std::vector<float> mesh(templ.size()), back(templ.size()), got(k);
    for (std::size_t f = 0; f < weights.size() / k; ++f) {
      const std::span<const float> truth(&weights[f * k], k);
      ASSERT_TRUE(model->compose(identity, truth, mesh).ok());
      ASSERT_TRUE(solver->solve(mesh, got).ok());
      ASSERT_TRUE(solver->recompose(got, back).ok());
      for (uint32_t j = 0; j < k; ++j) weight_error += std::abs(got[j] - truth[j]) / k;
      auto dist = [&](uint32_t i) {
        return std::hypot(back[3 * i] - mesh[3 * i], back[3 * i + 1] - mesh[3 * i + 1],
                          back[3 * i + 2] - mesh[3 * i + 2]);
      };
      double sum = 0, lip = 0;
      for (uint32_t i = 0; i < v; ++i) sum += dist(i);
      for (uint32_t i : masks->lip_vertices) lip = std::max<double>(lip, dist(i));
      vertex_error += sum / v;
      lip_error += lip;
      ++frames;
    }
  }
  ASSERT_GT(frames, 100);
  weight_error /= static_cast<double>(frames);
  vertex_error /= static_cast<double>(frames);
  lip_error /= static_cast<double>(frames);
  std::printf(
      "talker round trip, %lld frames: weight error %.4f, vertex error %.4f mm, lip "
      "error %.4f mm\n",
      static_cast<long long>(frames), weight_error, vertex_error, lip_error);
  EXPECT_LE(weight_error, 0.05);
  EXPECT_LE(vertex_error, 0.3);
  EXPECT_LE(lip_error, 0.5);
}

}  // namespace
}  // namespace mt::inference
