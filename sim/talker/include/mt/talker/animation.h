// The animation half of the synthetic talker: phonemes and audio → ARKit-style blendshape
// weights of the ICT face model (../shared/facekit/expressions.txt order) at 30 frames a
// second. Ground truth for training and for every metric.
//
// Timing. Frame f shows time f / 30 s of the utterance's audio; an utterance of N samples at
// 16 kHz has T = floor(30 N / 16000) frames (animation_frame_count()).
//
// Lower face (articulation, src/animation.cpp).
//   1. Coarticulation by dominance functions, after Cohen & Massaro (1993), "Modeling
//      coarticulation in synthetic visual speech", in Models and Techniques in Computer
//      Animation, pp. 139-156. Each phoneme s has, for each articulatory parameter p
//      (Articulator below), a target T_sp and a dominance
//          D_sp(t) = α_sp · exp(-θ_sp · max(0, |t - c_s| - h_s))        (exponent c = 1)
//      around its centre c_s, with θ_sp taken before the centre (anticipatory) or after it
//      (carry-over), and a plateau of half-width h_s (a fraction of the phoneme's half
//      length) so that long segments reach their targets. The parameter at time t is the
//      dominance-weighted mean F_p(t) = Σ_s D_sp T_sp / Σ_s D_sp. Magnitudes and rates per
//      class are in the table in animation.cpp; the salient ones: the lips of /p b m/
//      (closure) and of /f v/ (labiodental) are very dominant with fast rates; rounded
//      vowels' rounding has a slow anticipatory rate over low-dominance consonants
//      (anticipatory lip rounding: "a two" rounds during the /t/); the jaw of /s z f v/ is
//      dominant (a nearly closed jaw), of other consonants weak (the jaw follows the vowels).
//      A diphthong is two half-length segments (start targets, then end_* targets).
//   2. Mapping to blendshapes: jawOpen from the jaw parameter, scaled by the audio's loudness
//      (a smoothed RMS envelope, see loudness_envelope()); mouthFunnel / mouthPucker from
//      rounding (funnel for open rounded vowels, pucker for close ones); mouthStretch and
//      mouthSmile from spreading; mouthLowerDown with the jaw; mouthRollLower and
//      mouthUpperUp from the labiodental parameter (lower lip to the upper teeth, jaw nearly
//      closed); mouthPress at full closure. Then the speaker's style: amplitude,
//      jaw-vs-lips preference, left/right asymmetry. Tiny slow idle motion always.
//   3. mouthClose is solved, per frame, from the lip geometry: the signed vertical gap
//      between the upper inner lip (landmarks 61, 62, 63) and the lower (67, 66, 65),
//      g = y_upper - y_lower, is linear in the identity coefficients and the weights, so
//      with the other weights fixed the mouthClose weight that brings the widest of the
//      three gaps to kClosedLipGapMm is a closed-form solution; the closure parameter
//      (sharpened) blends from no mouthClose to that solution. The model's landmark rows
//      are all it needs (Puppeteer::create() keeps them: 100 + 53 gap vectors, 3 floats
//      each), so per identity "calibration" costs 300 multiply-adds.
//   4. A guard keeps every gap ≥ kMinLipGapMm (lips never pass through each other by more
//      than that): it takes back mouthClose, then the shapes that close the gap, and opens
//      the jaw as a last resort.
//
// Upper face (src/upper_face.cpp), independent of the phonemes except where stated: blinks
// as a renewal process (gamma intervals at the person's rate, fast close, slower open,
// sometimes double), brow raises tied to primary-stressed vowels (Phoneme::stress == 2) and
// loudness peaks and partly random, occasional small frowns, gaze fixations (0.3-2 s) joined
// by quick saccades with a small drift, slow idle noise on brows, squint and cheeks. The
// events are returned with the weights as ground truth.
//
// Determinism: every random draw comes from std::mt19937_64 streams derived from the
// per-sequence seed, through the project's own uniform/normal/gamma transforms (not std::
// distributions), so the same inputs and seed give the same weights bit for bit.
//
// Cost: 2.5–4.7 µs per frame on one thread of a 2-core x86 VM (`build/tests/talker_speed 300`,
// its second line): 4 hours of audio (432,000 frames) animate in about 2 s.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/facekit/face_model.h"
#include "mt/talker/speaker_style.h"
#include "mt/talker/speech.h"

namespace mt::talker {

inline constexpr int kAnimationFps = 30;
// Target of the widest inner-lip gap at full closure (lips lightly pressed), mm.
inline constexpr float kClosedLipGapMm = -0.3f;
// No inner-lip gap goes below this (the issue allows -3 mm), mm.
inline constexpr float kMinLipGapMm = -2.5f;

// floor(30 · samples / 16000).
uint32_t animation_frame_count(std::size_t audio_samples_16k);

// The articulatory parameters of the coarticulation model, each in [0, 1].
enum class Articulator : uint32_t {
  kJaw,          // jaw opening (vowel openness)
  kRounding,     // lip rounding / protrusion
  kSpreading,    // lip spreading
  kClosure,      // bilabial closure (1 at /p b m/; rest 0.45: lips lightly together)
  kLabiodental,  // lower lip to upper teeth (/f v/)
};
inline constexpr std::size_t kArticulatorCount = 5;

// The moment a phoneme's articulation is centred on, seconds: for a voiceless stop whose
// start espeak-ng's timing was moved back (event_s > start_s, see speech.h) the middle of its
// closure [start_s, event_s]; for everything else the middle of [start_s, end_s]. For /p b m/
// this is "the closure's midpoint".
double articulation_centre_s(const Phoneme& p);

// Per-frame articulatory parameters: values[f · kArticulatorCount + a].
struct ArticulatoryTrack {
  uint32_t frames = 0;
  std::vector<float> values;
  float at(uint32_t frame, Articulator a) const {
    return values[frame * kArticulatorCount + static_cast<uint32_t>(a)];
  }
};

// Step 1 above alone: the dominance-weighted parameters at frames 0..frames-1 for phonemes
// in time order (pauses "_" included; an unknown symbol uses phonemes.h's fallback entry).
// `smoothness` as in SpeakerStyle. Frames past the last phoneme are at rest. Pure function.
ArticulatoryTrack articulate(std::span<const Phoneme> phonemes, uint32_t frames,
                             float smoothness = 1.0f);

// Loudness per frame in [0, 1]: RMS of a 50 ms window centred on the frame time, relative to
// the utterance's loud level (the 98th percentile of the frames' RMS), to the power 0.6
// (Stevens' power law: loudness ∝ intensity^0.3), capped at 1, then smoothed forward and
// backward (zero phase, 40 ms time constant). All zeros when that loud level is below
// -60 dBFS (silence). `audio` is 16 kHz mono.
std::vector<float> loudness_envelope(std::span<const float> audio, uint32_t frames);

struct BlinkEvent {
  double start_s = 0.0;     // the lids start to close
  double duration_s = 0.0;  // closing + closed + opening, 0.1-0.3 s
  float peak = 1.0f;        // eyeBlink weight at full closure
  bool second_of_double = false;
};

struct SaccadeEvent {
  double start_s = 0.0;
  double duration_s = 0.0;
  // Gaze before and after, as (horizontal, vertical) in eyeLook weight units: +h towards the
  // subject's left (eyeLookOut_L, eyeLookIn_R), +v up (eyeLookUp_*).
  float from_h = 0.0f, from_v = 0.0f, to_h = 0.0f, to_v = 0.0f;
};

struct BrowEvent {
  enum class Kind { kStressRaise, kLoudnessRaise, kRandomRaise, kFrown };
  Kind kind = Kind::kRandomRaise;
  double start_s = 0.0;
  double duration_s = 0.0;
  float amount = 0.0f;  // peak weight of browInnerUp (raises) or browDown (frowns)
};

struct Animation {
  uint32_t frames = 0;
  uint32_t channels = 0;       // the model's expression count (53)
  std::vector<float> weights;  // frames × channels, row-major, model order, each in [0, 1]
  // Ground truth of the upper face, in time order.
  std::vector<BlinkEvent> blinks;
  std::vector<SaccadeEvent> saccades;
  std::vector<BrowEvent> brows;

  std::span<const float> frame(uint32_t f) const {
    return std::span<const float>(weights).subspan(std::size_t{f} * channels, channels);
  }
};

// Turns utterances into blendshape weights for one face model: the synthetic world's ground
// truth (the runtime's inference::Animator is the model's streaming output). Immutable after
// create(); animate() may run on any number of threads at once. Keeps only small copies of the
// model's data (names, landmark rows), not a reference: the model may be destroyed afterwards.
class Puppeteer {
 public:
  // kNotSupported naming the blendshape when the model lacks one the animation drives
  // (jawOpen, mouthClose, eyeBlink_L, ... : the ARKit names of expressions.txt).
  static Expected<Puppeteer> create(const facekit::FaceModel& model);

  // Weights for `utterance` (16 kHz mono audio and its phonemes), for the person with
  // `identity` (identity_count() coefficients, or empty for the mean face) and `style`,
  // seeded by `seed`. Errors: kInvalidArgument when the audio is not 16 kHz mono, the
  // identity has the wrong size or non-finite values, the style is out of range
  // (SpeakerStyle::validate) or the phonemes are out of order (start_s > end_s, a start
  // before the previous phoneme's start, non-finite times). Zero samples give zero frames;
  // no phonemes (or only pauses) give a face at rest that still blinks and looks around.
  Expected<Animation> animate(const Utterance& utterance, std::span<const float> identity,
                              const SpeakerStyle& style, uint64_t seed) const;
  // The same from phonemes and 16 kHz mono samples.
  Expected<Animation> animate(std::span<const Phoneme> phonemes, std::span<const float> audio,
                              std::span<const float> identity, const SpeakerStyle& style,
                              uint64_t seed) const;

  // The three signed inner-lip gaps (61↔67, 62↔66, 63↔65: y_upper - y_lower, mm) of the face
  // with `identity` (as above) posed with `weights` (channels() values). From the landmark
  // rows alone, so cheap; the same numbers a full compose() gives up to float rounding.
  std::array<float, 3> lip_gaps(std::span<const float> identity,
                                std::span<const float> weights) const;

  uint32_t channels() const { return static_cast<uint32_t>(names_.size()); }
  const std::vector<std::string>& channel_names() const { return names_; }

 private:
  Puppeteer() = default;
  // Identity part of the three gaps: neutral + Σ c_k · identity gap_k.
  std::array<float, 3> identity_gaps(std::span<const float> identity) const;

  std::vector<std::string> names_;
  uint32_t identity_count_ = 0;
  std::array<float, 3> neutral_gap_{};
  std::vector<float> identity_gap_;    // identity_count × 3
  std::vector<float> expression_gap_;  // channels × 3
  std::vector<uint32_t> index_;        // channel index of each driven shape (Shape order)
};

}  // namespace mt::talker
