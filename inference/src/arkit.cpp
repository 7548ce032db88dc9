// ARKit's 52 from the face model's shapes. Contract: include/mt/inference/arkit.h.
#include "mt/inference/arkit.h"

#include <algorithm>

namespace mt::inference {
namespace {

// The face model's spelling of an ARKit name: "...Left" → "..._L", "...Right" → "..._R".
std::string facekit_name(const std::string& arkit) {
  for (const auto& [side, suffix] : {std::pair{"Left", "_L"}, std::pair{"Right", "_R"}}) {
    const std::string s = side;
    if (arkit.size() > s.size() && arkit.compare(arkit.size() - s.size(), s.size(), s) == 0)
      return arkit.substr(0, arkit.size() - s.size()) + suffix;
  }
  return arkit;
}

}  // namespace

Expected<ArkitMapping> ArkitMapping::create(const std::vector<std::string>& names) {
  auto index = [&](const std::string& n) {
    const auto it = std::find(names.begin(), names.end(), n);
    return it == names.end() ? -1 : static_cast<int>(it - names.begin());
  };
  ArkitMapping m;
  for (std::size_t a = 0; a < kArkitShapeNames.size(); ++a) {
    const std::string arkit = kArkitShapeNames[a];
    m.from_[a] = {-1, -1};
    if (arkit == "tongueOut") continue;
    if (const int i = index(arkit);
        i >= 0) {  // jawLeft, mouthRight, ...: one shape of ARKit's name
      m.from_[a] = {i, -1};
      continue;
    }
    const std::string same = facekit_name(arkit);
    if (const int i = index(same); i >= 0) {
      m.from_[a] = {i, -1};
      continue;
    }
    const int l = index(same + "_L"), r = index(same + "_R");
    if (l < 0 || r < 0)
      return Error(Errc::kInvalidArgument, "ARKit's " + arkit +
                                               ": the expression shapes have neither " + same +
                                               " nor both of " + same + "_L and " + same + "_R");
    m.from_[a] = {l, r};
  }
  return m;
}

void ArkitMapping::map(std::span<const float> weights, std::span<float> arkit) const {
  for (std::size_t a = 0; a < from_.size() && a < arkit.size(); ++a) {
    const auto [i, j] = from_[a];
    if (i < 0) {
      arkit[a] = 0.0f;
    } else if (j < 0) {
      arkit[a] = weights[static_cast<std::size_t>(i)];
    } else {
      arkit[a] =
          0.5f * (weights[static_cast<std::size_t>(i)] + weights[static_cast<std::size_t>(j)]);
    }
  }
}

}  // namespace mt::inference
