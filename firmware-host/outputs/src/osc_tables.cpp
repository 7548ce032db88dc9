// The OSC senders' tables (mt/outputs/osc.h): which value each receiver's name gets from the
// frame's weights (ARKit's 52, kArkitShapeNames, and the visemes, kVisemeNames).
//
// Sources (names and rules, no code taken):
// - VMC: the protocol's specification (github.com/sh-akira/VirtualMotionCaptureProtocol,
//   docs/specification): bundled `/VMC/Ext/Blend/Val` ,sf then `/VMC/Ext/Blend/Apply`, receiver
//   port 39539. Perfect Sync clip names are ARKit's with a capital first letter, as VMagicMirror's
//   Perfect Sync page lists them (hinzka's naming); EVMC4U-based receivers match names without
//   regard to case. VRM 0.x's presets (UniVRM's BlendShapePreset): A I U E O are the vowels
//   aa ih ou E oh (vrm.dev), Blink_L / Blink_R the eyes.
// - Unified Expressions: VRCFaceTracking's UnifiedExpressions and its parameters
//   (github.com/benaclejames/VRCFaceTracking, VRCFaceTracking.Core/Params/Expressions/), the
//   ARKit compatibility table of its documentation (compatibility/arkit) and how its official
//   Live Link module feeds ARKit's weights into them (VRCFaceTracking/LiveLinkTrackingModule):
//   browDown drives both the lowerer and the pinch, browInnerUp and cheekPuff both sides,
//   mouthFunnel / mouthPucker all four quadrants, mouthSmile both the corner pull and the
//   slant, mouthLeft / mouthRight the upper and the lower lip, mouthShrug* the raisers. The
//   combined parameters follow that file's formulas (EyeLid = openness · 0.75 + wide · 0.25,
//   openness = 1 − blink; the simple BrowUp = 0.6 outer + 0.4 inner, BrowDown = 0.75 lowerer +
//   0.25 pinch, MouthSmile = 0.8 pull + 0.2 slant).
#include "mt/outputs/osc.h"

namespace mt::outputs {

namespace {

constexpr OscShape kPerfectSync[] = {
    {"EyeBlinkLeft", {{"eyeBlinkLeft"}}},
    {"EyeLookDownLeft", {{"eyeLookDownLeft"}}},
    {"EyeLookInLeft", {{"eyeLookInLeft"}}},
    {"EyeLookOutLeft", {{"eyeLookOutLeft"}}},
    {"EyeLookUpLeft", {{"eyeLookUpLeft"}}},
    {"EyeSquintLeft", {{"eyeSquintLeft"}}},
    {"EyeWideLeft", {{"eyeWideLeft"}}},
    {"EyeBlinkRight", {{"eyeBlinkRight"}}},
    {"EyeLookDownRight", {{"eyeLookDownRight"}}},
    {"EyeLookInRight", {{"eyeLookInRight"}}},
    {"EyeLookOutRight", {{"eyeLookOutRight"}}},
    {"EyeLookUpRight", {{"eyeLookUpRight"}}},
    {"EyeSquintRight", {{"eyeSquintRight"}}},
    {"EyeWideRight", {{"eyeWideRight"}}},
    {"JawForward", {{"jawForward"}}},
    {"JawLeft", {{"jawLeft"}}},
    {"JawRight", {{"jawRight"}}},
    {"JawOpen", {{"jawOpen"}}},
    {"MouthClose", {{"mouthClose"}}},
    {"MouthFunnel", {{"mouthFunnel"}}},
    {"MouthPucker", {{"mouthPucker"}}},
    {"MouthLeft", {{"mouthLeft"}}},
    {"MouthRight", {{"mouthRight"}}},
    {"MouthSmileLeft", {{"mouthSmileLeft"}}},
    {"MouthSmileRight", {{"mouthSmileRight"}}},
    {"MouthFrownLeft", {{"mouthFrownLeft"}}},
    {"MouthFrownRight", {{"mouthFrownRight"}}},
    {"MouthDimpleLeft", {{"mouthDimpleLeft"}}},
    {"MouthDimpleRight", {{"mouthDimpleRight"}}},
    {"MouthStretchLeft", {{"mouthStretchLeft"}}},
    {"MouthStretchRight", {{"mouthStretchRight"}}},
    {"MouthRollLower", {{"mouthRollLower"}}},
    {"MouthRollUpper", {{"mouthRollUpper"}}},
    {"MouthShrugLower", {{"mouthShrugLower"}}},
    {"MouthShrugUpper", {{"mouthShrugUpper"}}},
    {"MouthPressLeft", {{"mouthPressLeft"}}},
    {"MouthPressRight", {{"mouthPressRight"}}},
    {"MouthLowerDownLeft", {{"mouthLowerDownLeft"}}},
    {"MouthLowerDownRight", {{"mouthLowerDownRight"}}},
    {"MouthUpperUpLeft", {{"mouthUpperUpLeft"}}},
    {"MouthUpperUpRight", {{"mouthUpperUpRight"}}},
    {"BrowDownLeft", {{"browDownLeft"}}},
    {"BrowDownRight", {{"browDownRight"}}},
    {"BrowInnerUp", {{"browInnerUp"}}},
    {"BrowOuterUpLeft", {{"browOuterUpLeft"}}},
    {"BrowOuterUpRight", {{"browOuterUpRight"}}},
    {"CheekPuff", {{"cheekPuff"}}},
    {"CheekSquintLeft", {{"cheekSquintLeft"}}},
    {"CheekSquintRight", {{"cheekSquintRight"}}},
    {"NoseSneerLeft", {{"noseSneerLeft"}}},
    {"NoseSneerRight", {{"noseSneerRight"}}},
    {"TongueOut", {{"tongueOut"}}},
};

constexpr OscShape kVrmPresets[] = {
    {"A", {{"viseme_aa"}}},
    {"I", {{"viseme_I"}}},
    {"U", {{"viseme_U"}}},
    {"E", {{"viseme_E"}}},
    {"O", {{"viseme_O"}}},
    {"Blink_L", {{"eyeBlinkLeft"}}},
    {"Blink_R", {{"eyeBlinkRight"}}},
};

constexpr OscShape kUnified[] = {
    // Base shapes (UnifiedExpressions), from ARKit as VRCFaceTracking's Live Link module does.
    {"EyeSquintRight", {{"eyeSquintRight"}}},
    {"EyeSquintLeft", {{"eyeSquintLeft"}}},
    {"EyeWideRight", {{"eyeWideRight"}}},
    {"EyeWideLeft", {{"eyeWideLeft"}}},
    {"BrowPinchRight", {{"browDownRight"}}},
    {"BrowPinchLeft", {{"browDownLeft"}}},
    {"BrowLowererRight", {{"browDownRight"}}},
    {"BrowLowererLeft", {{"browDownLeft"}}},
    {"BrowInnerUpRight", {{"browInnerUp"}}},
    {"BrowInnerUpLeft", {{"browInnerUp"}}},
    {"BrowOuterUpRight", {{"browOuterUpRight"}}},
    {"BrowOuterUpLeft", {{"browOuterUpLeft"}}},
    {"CheekSquintRight", {{"cheekSquintRight"}}},
    {"CheekSquintLeft", {{"cheekSquintLeft"}}},
    {"CheekPuffRight", {{"cheekPuff"}}},
    {"CheekPuffLeft", {{"cheekPuff"}}},
    {"JawOpen", {{"jawOpen"}}},
    {"JawRight", {{"jawRight"}}},
    {"JawLeft", {{"jawLeft"}}},
    {"JawForward", {{"jawForward"}}},
    {"MouthClosed", {{"mouthClose"}}},
    {"LipSuckUpperRight", {{"mouthRollUpper"}}},
    {"LipSuckUpperLeft", {{"mouthRollUpper"}}},
    {"LipSuckLowerRight", {{"mouthRollLower"}}},
    {"LipSuckLowerLeft", {{"mouthRollLower"}}},
    {"LipFunnelUpperRight", {{"mouthFunnel"}}},
    {"LipFunnelUpperLeft", {{"mouthFunnel"}}},
    {"LipFunnelLowerRight", {{"mouthFunnel"}}},
    {"LipFunnelLowerLeft", {{"mouthFunnel"}}},
    {"LipPuckerUpperRight", {{"mouthPucker"}}},
    {"LipPuckerUpperLeft", {{"mouthPucker"}}},
    {"LipPuckerLowerRight", {{"mouthPucker"}}},
    {"LipPuckerLowerLeft", {{"mouthPucker"}}},
    {"MouthUpperUpRight", {{"mouthUpperUpRight"}}},
    {"MouthUpperUpLeft", {{"mouthUpperUpLeft"}}},
    {"MouthUpperDeepenRight", {{"mouthUpperUpRight"}}},
    {"MouthUpperDeepenLeft", {{"mouthUpperUpLeft"}}},
    {"NoseSneerRight", {{"noseSneerRight"}}},
    {"NoseSneerLeft", {{"noseSneerLeft"}}},
    {"MouthLowerDownRight", {{"mouthLowerDownRight"}}},
    {"MouthLowerDownLeft", {{"mouthLowerDownLeft"}}},
    {"MouthUpperRight", {{"mouthRight"}}},
    {"MouthUpperLeft", {{"mouthLeft"}}},
    {"MouthLowerRight", {{"mouthRight"}}},
    {"MouthLowerLeft", {{"mouthLeft"}}},
    {"MouthCornerPullRight", {{"mouthSmileRight"}}},
    {"MouthCornerPullLeft", {{"mouthSmileLeft"}}},
    {"MouthCornerSlantRight", {{"mouthSmileRight"}}},
    {"MouthCornerSlantLeft", {{"mouthSmileLeft"}}},
    {"MouthFrownRight", {{"mouthFrownRight"}}},
    {"MouthFrownLeft", {{"mouthFrownLeft"}}},
    {"MouthStretchRight", {{"mouthStretchRight"}}},
    {"MouthStretchLeft", {{"mouthStretchLeft"}}},
    {"MouthDimpleRight", {{"mouthDimpleRight"}}},
    {"MouthDimpleLeft", {{"mouthDimpleLeft"}}},
    {"MouthRaiserUpper", {{"mouthShrugUpper"}}},
    {"MouthRaiserLower", {{"mouthShrugLower"}}},
    {"MouthPressRight", {{"mouthPressRight"}}},
    {"MouthPressLeft", {{"mouthPressLeft"}}},
    {"TongueOut", {{"tongueOut"}}},
    // The combined parameters avatars are commonly built with (UnifiedExpressionsParameters).
    {"EyeLidRight", {{"eyeBlinkRight", -0.75f}, {"eyeWideRight", 0.25f}}, 0.75f},
    {"EyeLidLeft", {{"eyeBlinkLeft", -0.75f}, {"eyeWideLeft", 0.25f}}, 0.75f},
    {"EyeLid",
     {{"eyeBlinkRight", -0.375f},
      {"eyeBlinkLeft", -0.375f},
      {"eyeWideRight", 0.125f},
      {"eyeWideLeft", 0.125f}},
     0.75f},
    {"EyeSquint", {{"eyeSquintRight", 0.5f}, {"eyeSquintLeft", 0.5f}}},
    {"BrowUpRight", {{"browOuterUpRight", 0.6f}, {"browInnerUp", 0.4f}}},
    {"BrowUpLeft", {{"browOuterUpLeft", 0.6f}, {"browInnerUp", 0.4f}}},
    {"BrowDownRight", {{"browDownRight"}}},  // 0.75 lowerer + 0.25 pinch, both browDown
    {"BrowDownLeft", {{"browDownLeft"}}},
    {"BrowInnerUp", {{"browInnerUp"}}},
    {"BrowOuterUp", {{"browOuterUpRight", 0.5f}, {"browOuterUpLeft", 0.5f}}},
    {"CheekSquint", {{"cheekSquintRight", 0.5f}, {"cheekSquintLeft", 0.5f}}},
    {"CheekPuffSuckRight", {{"cheekPuff"}}},  // puff − suck; ARKit has no suck
    {"CheekPuffSuckLeft", {{"cheekPuff"}}},
    {"CheekPuffSuck", {{"cheekPuff"}}},
    {"JawX", {{"jawRight"}, {"jawLeft", -1.0f}}, 0.0f, -1.0f},
    {"JawZ", {{"jawForward"}}, 0.0f, -1.0f},  // forward − backward
    {"MouthUpperX", {{"mouthRight"}, {"mouthLeft", -1.0f}}, 0.0f, -1.0f},
    {"MouthLowerX", {{"mouthRight"}, {"mouthLeft", -1.0f}}, 0.0f, -1.0f},
    {"MouthX", {{"mouthRight"}, {"mouthLeft", -1.0f}}, 0.0f, -1.0f},
    {"LipSuckUpper", {{"mouthRollUpper"}}},
    {"LipSuckLower", {{"mouthRollLower"}}},
    {"LipSuck", {{"mouthRollUpper", 0.5f}, {"mouthRollLower", 0.5f}}},
    {"LipFunnel", {{"mouthFunnel"}}},
    {"LipPucker", {{"mouthPucker"}}},
    {"MouthUpperUp", {{"mouthUpperUpRight", 0.5f}, {"mouthUpperUpLeft", 0.5f}}},
    {"MouthLowerDown", {{"mouthLowerDownRight", 0.5f}, {"mouthLowerDownLeft", 0.5f}}},
    {"MouthOpen",
     {{"mouthUpperUpRight", 0.25f},
      {"mouthUpperUpLeft", 0.25f},
      {"mouthLowerDownRight", 0.25f},
      {"mouthLowerDownLeft", 0.25f}}},
    {"MouthSmileRight", {{"mouthSmileRight"}}},  // 0.8 pull + 0.2 slant, both mouthSmile
    {"MouthSmileLeft", {{"mouthSmileLeft"}}},
    {"SmileFrownRight", {{"mouthSmileRight"}, {"mouthFrownRight", -1.0f}}, 0.0f, -1.0f},
    {"SmileFrownLeft", {{"mouthSmileLeft"}, {"mouthFrownLeft", -1.0f}}, 0.0f, -1.0f},
    {"SmileFrown",
     {{"mouthSmileRight", 0.5f},
      {"mouthSmileLeft", 0.5f},
      {"mouthFrownRight", -0.5f},
      {"mouthFrownLeft", -0.5f}},
     0.0f,
     -1.0f},
    {"MouthStretch", {{"mouthStretchRight", 0.5f}, {"mouthStretchLeft", 0.5f}}},
    {"MouthPress", {{"mouthPressRight", 0.5f}, {"mouthPressLeft", 0.5f}}},
    {"MouthDimple", {{"mouthDimpleRight", 0.5f}, {"mouthDimpleLeft", 0.5f}}},
    {"NoseSneer", {{"noseSneerRight", 0.5f}, {"noseSneerLeft", 0.5f}}},
};

}  // namespace

std::span<const OscShape> vmc_perfect_sync_shapes() { return kPerfectSync; }
std::span<const OscShape> vmc_vrm_preset_shapes() { return kVrmPresets; }
std::span<const OscShape> unified_expressions_shapes() { return kUnified; }

}  // namespace mt::outputs
