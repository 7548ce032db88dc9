// The blendshape name tables avatars use, and ARKit's 52 weights from the face model's 53
// (issue 20, docs/avatars.md).
//
// The face model (ICT FaceKit) names its 53 expression shapes as ARKit does, with "_L"/"_R" for
// ARKit's "Left"/"Right" (the face's own left and right, as ARKit's; jawLeft, mouthLeft and
// their Right are one shape each, spelt as ARKit spells them), and splits two of ARKit's
// shapes in halves: browInnerUp and cheekPuff. ARKit's 52 are then: each shape of the same
// name, browInnerUp and cheekPuff the mean of their halves, and tongueOut 0 (the face model has
// no tongue).
#pragma once

#include <array>
#include <span>
#include <string>
#include <vector>

#include "mt/core/error.h"

namespace mt::inference {

// ICT FaceKit's expression shapes, in its expressions.f32 order (../shared/facekit).
inline constexpr std::array<const char*, 53> kFaceKitShapeNames = {
    "browDown_L",       "browDown_R",       "browInnerUp_L",  "browInnerUp_R",   "browOuterUp_L",
    "browOuterUp_R",    "cheekPuff_L",      "cheekPuff_R",    "cheekSquint_L",   "cheekSquint_R",
    "eyeBlink_L",       "eyeBlink_R",       "eyeLookDown_L",  "eyeLookDown_R",   "eyeLookIn_L",
    "eyeLookIn_R",      "eyeLookOut_L",     "eyeLookOut_R",   "eyeLookUp_L",     "eyeLookUp_R",
    "eyeSquint_L",      "eyeSquint_R",      "eyeWide_L",      "eyeWide_R",       "jawForward",
    "jawLeft",          "jawOpen",          "jawRight",       "mouthClose",      "mouthDimple_L",
    "mouthDimple_R",    "mouthFrown_L",     "mouthFrown_R",   "mouthFunnel",     "mouthLeft",
    "mouthLowerDown_L", "mouthLowerDown_R", "mouthPress_L",   "mouthPress_R",    "mouthPucker",
    "mouthRight",       "mouthRollLower",   "mouthRollUpper", "mouthShrugLower", "mouthShrugUpper",
    "mouthSmile_L",     "mouthSmile_R",     "mouthStretch_L", "mouthStretch_R",  "mouthUpperUp_L",
    "mouthUpperUp_R",   "noseSneer_L",      "noseSneer_R"};

// ARKit's 52 (ARFaceAnchor.BlendShapeLocation), in the order Live Link Face sends them (the
// first 52 of Unreal's EARFaceBlendShape).
inline constexpr std::array<const char*, 52> kArkitShapeNames = {
    "eyeBlinkLeft",      "eyeLookDownLeft",    "eyeLookInLeft",
    "eyeLookOutLeft",    "eyeLookUpLeft",      "eyeSquintLeft",
    "eyeWideLeft",       "eyeBlinkRight",      "eyeLookDownRight",
    "eyeLookInRight",    "eyeLookOutRight",    "eyeLookUpRight",
    "eyeSquintRight",    "eyeWideRight",       "jawForward",
    "jawLeft",           "jawRight",           "jawOpen",
    "mouthClose",        "mouthFunnel",        "mouthPucker",
    "mouthLeft",         "mouthRight",         "mouthSmileLeft",
    "mouthSmileRight",   "mouthFrownLeft",     "mouthFrownRight",
    "mouthDimpleLeft",   "mouthDimpleRight",   "mouthStretchLeft",
    "mouthStretchRight", "mouthRollLower",     "mouthRollUpper",
    "mouthShrugLower",   "mouthShrugUpper",    "mouthPressLeft",
    "mouthPressRight",   "mouthLowerDownLeft", "mouthLowerDownRight",
    "mouthUpperUpLeft",  "mouthUpperUpRight",  "browDownLeft",
    "browDownRight",     "browInnerUp",        "browOuterUpLeft",
    "browOuterUpRight",  "cheekPuff",          "cheekSquintLeft",
    "cheekSquintRight",  "noseSneerLeft",      "noseSneerRight",
    "tongueOut"};

// ARKit's 52 from weights of shapes named `names` (the face model's, in any order).
class ArkitMapping {
 public:
  // kInvalidArgument naming the first ARKit shape none of `names` gives (tongueOut excepted).
  static Expected<ArkitMapping> create(const std::vector<std::string>& names);
  // weights: one per name given to create(); arkit: 52.
  void map(std::span<const float> weights, std::span<float> arkit) const;

 private:
  // Per ARKit shape: up to two source indices (-1: none), averaged.
  std::array<std::array<int, 2>, 52> from_{};
};

}  // namespace mt::inference
