// The blendshapes the animation drives, by ARKit name, and the upper-face generator's entry
// point. Internal to mt_talker (animation.cpp, upper_face.cpp).
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "mt/talker/animation.h"

namespace mt::talker::anim {

enum Shape : uint32_t {
  kJawOpen,
  kMouthClose,
  kMouthFunnel,
  kMouthPucker,
  kMouthRollLower,
  kMouthUpperUpL,
  kMouthUpperUpR,
  kMouthLowerDownL,
  kMouthLowerDownR,
  kMouthPressL,
  kMouthPressR,
  kMouthStretchL,
  kMouthStretchR,
  kMouthSmileL,
  kMouthSmileR,
  kEyeBlinkL,
  kEyeBlinkR,
  kEyeLookUpL,
  kEyeLookUpR,
  kEyeLookDownL,
  kEyeLookDownR,
  kEyeLookInL,
  kEyeLookInR,
  kEyeLookOutL,
  kEyeLookOutR,
  kEyeSquintL,
  kEyeSquintR,
  kEyeWideL,
  kEyeWideR,
  kBrowDownL,
  kBrowDownR,
  kBrowInnerUpL,
  kBrowInnerUpR,
  kBrowOuterUpL,
  kBrowOuterUpR,
  kCheekSquintL,
  kCheekSquintR,
  kShapeCount,
};

// ARKit names in Shape order.
const std::array<const char*, kShapeCount>& shape_names();

struct UpperFaceInput {
  uint32_t frames = 0;
  std::span<const Phoneme> phonemes;
  std::span<const float> loudness;  // per frame, [0, 1]
  const SpeakerStyle* style = nullptr;
  uint64_t seed = 0;
};

// Writes the upper-face channels (eyeBlink*, eyeLook*, eyeSquint*, eyeWide*, brow*,
// cheekSquint*) of every frame into `weights` (frames × channels, `index` maps Shape to the
// channel) and appends the events to `out`. Values are not yet clamped.
void animate_upper_face(const UpperFaceInput& in, std::span<const uint32_t> index,
                        uint32_t channels, std::span<float> weights, Animation& out);

}  // namespace mt::talker::anim
