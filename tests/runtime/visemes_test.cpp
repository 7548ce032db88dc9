// The visemes (mt/inference/visemes.h): weights in [0, 1] summing to 1, each pose made back
// from its fit, refusals, and on the talker's data (the tiny dataset's test split) the
// viseme a phoneme's middle shows, or one that looks the same, for the visemes the lips show.
#include "mt/inference/visemes.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <numeric>

#include "mt/inference/arkit.h"
#include "mt/talker/phonemes.h"

namespace mt::inference {
namespace {

const std::string kModels = MT_TEST_MODELS;

std::vector<std::string> arkit_names() {
  return {kArkitShapeNames.begin(), kArkitShapeNames.end()};
}

// ARKit weights that are exactly `pose` on the mouth and `other` elsewhere.
std::vector<float> with_mouth(const std::array<float, kVisemeMouthShapes>& pose, float other) {
  std::vector<float> w(52, other);
  const auto names = arkit_names();
  for (std::size_t i = 0; i < kVisemeMouthShapes; ++i)
    w[static_cast<std::size_t>(std::find(names.begin(), names.end(), kVisemeMouthNames[i]) -
                               names.begin())] = pose[i];
  return w;
}

std::size_t strongest(const std::vector<float>& v) {
  return static_cast<std::size_t>(std::max_element(v.begin(), v.end()) - v.begin());
}

TEST(Visemes, TheRestIsSilenceAndEveryPoseIsMadeBackFromTheFit) {
  auto fit = VisemeFit::create(arkit_names());
  ASSERT_TRUE(fit.ok()) << fit.error().message();
  std::vector<float> v(kVisemeCount);
  fit->fit(std::vector<float>(52, 0.0f), v);
  EXPECT_FLOAT_EQ(v[0], 1.0f) << "a face at rest says nothing";
  for (std::size_t k = 1; k < kVisemeCount; ++k) {
    // The eyes and brows do not matter: only the mouth is fitted.
    fit->fit(with_mouth(kVisemePoses[k], 0.7f), v);
    EXPECT_NEAR(std::accumulate(v.begin(), v.end(), 0.0f), 1.0f, 1e-5f) << kOvrVisemeNames[k];
    for (float x : v) {
      EXPECT_GE(x, 0.0f);
      EXPECT_LE(x, 1.0f);
    }
    // Several poses nearly coincide (the tongue's consonants; ih and SS; oh and ou), so a pose
    // may come back as a mix of its look-alikes; the mix makes the same mouth.
    double residual = 0, norm = 0;
    for (std::size_t i = 0; i < kVisemeMouthShapes; ++i) {
      double made = 0;
      for (std::size_t j = 1; j < kVisemeCount; ++j) made += v[j] * kVisemePoses[j][i];
      residual += (made - kVisemePoses[k][i]) * (made - kVisemePoses[k][i]);
      norm += kVisemePoses[k][i] * kVisemePoses[k][i];
    }
    EXPECT_LE(std::sqrt(residual), 0.1 * std::sqrt(norm)) << kOvrVisemeNames[k];
  }
  // Poses that stand apart come back as themselves.
  for (const char* distinct : {"PP", "FF", "aa"}) {
    const auto k = static_cast<std::size_t>(
        std::find_if(kOvrVisemeNames.begin(), kOvrVisemeNames.end(),
                     [&](const char* n) { return std::string(n) == distinct; }) -
        kOvrVisemeNames.begin());
    fit->fit(with_mouth(kVisemePoses[k], 0.0f), v);
    EXPECT_EQ(strongest(v), k) << distinct;
    EXPECT_GT(v[k], 0.5f) << distinct;
  }
}

TEST(Visemes, AStrongerMouthThanAnyPoseStillSumsToOne) {
  auto fit = VisemeFit::create(arkit_names());
  ASSERT_TRUE(fit.ok());
  std::vector<float> v(kVisemeCount);
  fit->fit(std::vector<float>(52, 1.0f), v);
  EXPECT_NEAR(std::accumulate(v.begin(), v.end(), 0.0f), 1.0f, 1e-5f);
  EXPECT_GE(v[0], 0.0f);
}

TEST(Visemes, WeightsWithoutTheMouthShapesAreRefusedNamingOne) {
  auto fit = VisemeFit::create({"eyeBlinkLeft", "jawOpen"});
  ASSERT_FALSE(fit.ok());
  EXPECT_NE(fit.error().message().find("'jawForward'"), std::string::npos);
  EXPECT_EQ(viseme_look(kVisemeCount), -1);
  EXPECT_EQ(std::string(kVisemeNames[12]), "viseme_I");  // Ready Player Me's name for ih
}

// On the talker's test split: at the middle of each phoneme, the strongest viseme of its true
// weights looks like the phoneme's own, for the visemes the lips show.
TEST(Visemes, ThePhonemesTheLipsShowAreNamedOnTheTalkersData) {
  std::ifstream dataset_in(kModels + "/dataset/dataset.json");
  const nlohmann::json dataset = nlohmann::json::parse(dataset_in);
  const std::vector<std::string> face = dataset.at("expression_names");
  const int fps = dataset.at("fps");
  auto arkit = ArkitMapping::create(face);
  ASSERT_TRUE(arkit.ok());
  auto fit = VisemeFit::create(arkit_names());
  ASSERT_TRUE(fit.ok());
  std::array<int, 7> seen{}, named{};
  std::vector<float> a(52), v(kVisemeCount);
  for (const auto& seq : std::filesystem::directory_iterator(kModels + "/dataset/test")) {
    std::ifstream meta_in(seq.path() / "meta.json");
    const nlohmann::json meta = nlohmann::json::parse(meta_in);
    const std::size_t frames = meta.at("frames");
    std::vector<float> w(frames * face.size());
    std::ifstream w_in(seq.path() / "weights.f32", std::ios::binary);
    w_in.read(reinterpret_cast<char*>(w.data()), static_cast<std::streamsize>(w.size() * 4));
    ASSERT_TRUE(w_in) << seq.path();
    for (const auto& p : meta.at("phonemes")) {
      const char* ovr = talker::ovr_viseme(talker::phoneme_info(p.at("symbol")));
      if (ovr == nullptr) continue;
      const double mid = 0.5 * (p.at("start_s").get<double>() + p.at("end_s").get<double>());
      const auto f = static_cast<std::size_t>(std::lround(mid * fps));
      if (f >= frames) continue;
      const auto truth = static_cast<std::size_t>(
          std::find_if(kOvrVisemeNames.begin(), kOvrVisemeNames.end(),
                       [&](const char* n) { return std::string(n) == ovr; }) -
          kOvrVisemeNames.begin());
      arkit->map(std::span<const float>(&w[f * face.size()], face.size()), a);
      fit->fit(a, v);
      const int look = viseme_look(truth);
      ++seen[static_cast<std::size_t>(look)];
      if (viseme_look(strongest(v)) == look) ++named[static_cast<std::size_t>(look)];
    }
  }
  auto share = [&](int look) {
    const auto l = static_cast<std::size_t>(look);
    return seen[l] ? static_cast<double>(named[l]) / seen[l] : 0.0;
  };
  std::printf(
      "[ measured ] visemes named at phoneme middles: silence %.2f, PP %.2f, FF %.2f, "
      "aa %.2f, E/ih %.2f, oh/ou/CH %.2f, tongue consonants %.2f\n",
      share(0), share(1), share(2), share(4), share(5), share(6), share(3));
  ASSERT_GT(seen[1] + seen[2] + seen[6], 30) << "the split has lip phonemes";
  // `meshtalk-lab visemes` on the default dataset's 1200 test sequences: silence 0.72, PP 0.96,
  // FF 1.00, aa 0.56, E/ih 0.57, oh/ou/CH 0.90, the tongue's consonants 0.14.
  EXPECT_GE(share(1), 0.8) << "lips closed: p b m";
  EXPECT_GE(share(2), 0.8) << "lip on teeth: f v";
  EXPECT_GE(share(6), 0.7) << "rounded or pushed out: oh ou CH";
  EXPECT_GE(share(4), 0.4) << "open: aa";
}

}  // namespace
}  // namespace mt::inference
