// The visemes from ARKit's mouth weights. Contract: include/mt/inference/visemes.h.
#include "mt/inference/visemes.h"

#include <algorithm>

namespace mt::inference {

namespace {
constexpr float kRidge = 0.002f;
constexpr int kSweeps = 64;
}  // namespace

const std::array<const char*, kVisemeMouthShapes> kVisemeMouthNames = {
    "jawForward",          "jawLeft",          "jawRight",         "jawOpen",
    "mouthClose",          "mouthFunnel",      "mouthPucker",      "mouthLeft",
    "mouthRight",          "mouthSmileLeft",   "mouthSmileRight",  "mouthFrownLeft",
    "mouthFrownRight",     "mouthDimpleLeft",  "mouthDimpleRight", "mouthStretchLeft",
    "mouthStretchRight",   "mouthRollLower",   "mouthRollUpper",   "mouthShrugLower",
    "mouthShrugUpper",     "mouthPressLeft",   "mouthPressRight",  "mouthLowerDownLeft",
    "mouthLowerDownRight", "mouthUpperUpLeft", "mouthUpperUpRight"};

// clang-format off
// Measured by `meshtalk-lab visemes` (docs/avatars.md, "Visemes").
const std::array<std::array<float, kVisemeMouthShapes>, kVisemeCount> kVisemePoses = {{
#include "viseme_poses.inc"
}};
// clang-format on

int viseme_look(std::size_t viseme) {
  static constexpr int kLook[kVisemeCount] = {0, 1, 2, 3, 3, 3, 6, 3, 3, 3, 4, 5, 5, 6, 6};
  return viseme < kVisemeCount ? kLook[viseme] : -1;
}

Expected<VisemeFit> VisemeFit::create(
    const std::vector<std::string>& arkit_names,
    const std::array<std::array<float, kVisemeMouthShapes>, kVisemeCount>& poses) {
  VisemeFit f;
  for (std::size_t i = 0; i < kVisemeMouthShapes; ++i) {
    const auto it = std::find(arkit_names.begin(), arkit_names.end(), kVisemeMouthNames[i]);
    if (it == arkit_names.end())
      return Error(Errc::kInvalidArgument,
                   std::string("visemes: the weights have no '") + kVisemeMouthNames[i] + "'");
    f.source_[i] = static_cast<std::size_t>(it - arkit_names.begin());
  }
  for (std::size_t k = 0; k < kFitted; ++k) f.poses_[k] = poses[k + 1];
  for (std::size_t a = 0; a < kFitted; ++a)
    for (std::size_t b = 0; b < kFitted; ++b) {
      float dot = a == b ? kRidge : 0.0f;
      for (std::size_t i = 0; i < kVisemeMouthShapes; ++i) dot += f.poses_[a][i] * f.poses_[b][i];
      f.gram_[a][b] = dot;
    }
  return f;
}

void VisemeFit::fit(std::span<const float> weights, std::span<float> visemes) const {
  std::array<float, kVisemeMouthShapes> m{};
  for (std::size_t i = 0; i < kVisemeMouthShapes; ++i)
    m[i] = source_[i] < weights.size() ? weights[source_[i]] : 0.0f;
  std::array<float, kFitted> rhs{}, c{};
  for (std::size_t k = 0; k < kFitted; ++k)
    for (std::size_t i = 0; i < kVisemeMouthShapes; ++i) rhs[k] += poses_[k][i] * m[i];
  for (int sweep = 0; sweep < kSweeps; ++sweep)
    for (std::size_t k = 0; k < kFitted; ++k) {
      float r = rhs[k];
      for (std::size_t j = 0; j < kFitted; ++j)
        if (j != k) r -= gram_[k][j] * c[j];
      c[k] = std::clamp(r / gram_[k][k], 0.0f, 1.0f);
    }
  float sum = 0.0f;
  for (float v : c) sum += v;
  const float scale = sum > 1.0f ? 1.0f / sum : 1.0f;
  float used = 0.0f;
  for (std::size_t k = 0; k < kFitted; ++k) {
    visemes[k + 1] = c[k] * scale;
    used += visemes[k + 1];
  }
  visemes[0] = std::max(0.0f, 1.0f - used);
}

}  // namespace mt::inference
