// A person's speaking and face-motion style for the synthetic talker's animation
// (animation.h): how widely they articulate, how smoothly, which side of the mouth moves
// more, whether they talk with the jaw or the lips, and their blinks, brows and gaze.
//
// A style is plain data. random(seed) draws one from the population the dataset uses; every
// field has a documented range, and validate() checks a hand-made style against it.
// Thread-safe: value type.
#pragma once

#include <cstdint>
#include <string>

#include "mt/core/error.h"

namespace mt::talker {

struct SpeakerStyle {
  // Mouth.
  float amplitude = 1.0f;      // [0.75, 1.25] scale of every mouth and jaw shape (articulation)
  float smoothness = 1.0f;     // [0.75, 1.35] widens every dominance function (time constants
                               // ÷ smoothness, in seconds, so independent of speaking rate):
                               // more coarticulation, softer transitions
  float asymmetry = 0.0f;      // [-0.06, 0.06] _L shapes × (1 + asymmetry), _R × (1 - asymmetry)
  float jaw_vs_lips = 0.0f;    // [-1, 1] +1 talks with the jaw (jaw × 1.2, lip shapes × 0.8),
                               // -1 with the lips (jaw × 0.8, lips × 1.2)
  float loudness_gain = 0.6f;  // [0.4, 0.8] share of the jaw opening that follows loudness
  // Upper face.
  float blink_rate_per_min = 17.0f;  // [13, 20] blinks a minute, doubles counted as two (so
                                     // that a few minutes' count stays within 10-25)
  float blink_duration_s = 0.19f;    // [0.14, 0.25] mean closing + opening time
  float double_blink_prob = 0.08f;   // [0, 0.2] chance that a blink is followed by a second
  float brow_expressiveness = 1.0f;  // [0.6, 1.3] scale of brow raises and frowns
  float brow_stress_prob = 0.5f;     // [0.3, 0.75] chance that a stressed syllable raises brows
  float fixation_mean_s = 0.9f;      // [0.6, 1.3] mean gaze fixation (each one 0.3-2 s)
  float gaze_spread = 1.0f;          // [0.6, 1.3] scale of gaze excursions

  // A style drawn from the population (uniform in each range above, independent fields;
  // double_blink_prob uniform in [0.03, 0.15]).
  // Deterministic: the same seed gives the same style on every platform (no std::
  // distributions, whose output differs between standard libraries).
  static SpeakerStyle random(uint64_t seed);

  // kInvalidArgument naming the first field outside its range (or not finite).
  Status validate() const;

  // meta.json form: {"amplitude":1.0,"smoothness":1.0,...}.
  std::string to_json() const;
};

}  // namespace mt::talker
