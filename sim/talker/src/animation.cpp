#include "mt/talker/animation.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "anim_random.h"
#include "anim_shapes.h"
#include "mt/talker/phonemes.h"

namespace mt::talker {
namespace {

using anim::Rng;
using anim::Shape;
using anim::SlowNoise;
using anim::smoothstep;
using anim::Stream;

constexpr double kFrameS = 1.0 / kAnimationFps;
constexpr std::size_t kA = kArticulatorCount;

// ------------------------------------------------------------------------------------------
// Coarticulation (animation.h, step 1).

struct Dominance {
  float alpha;   // magnitude α
  float before;  // θ before the centre (anticipatory), 1/s
  float after;   // θ after the centre (carry-over), 1/s
};

struct Segment {
  double centre = 0.0;
  double plateau = 0.0;  // half-width h, s
  std::array<float, kA> target{};
  std::array<Dominance, kA> dom{};
};

// Rest posture (silence): jaw closed, lips lightly together.
constexpr std::array<float, kA> kRest = {0.0f, 0.0f, 0.0f, 0.45f, 0.0f};

bool is_sibilant_alveolar(const PhonemeInfo& p) {
  return (p.manner == Manner::kFricative || p.manner == Manner::kAffricate) &&
         (p.place == Place::kAlveolar || p.place == Place::kRetroflex);
}

// The per-class dominance table. α: how strongly the segment holds a parameter against its
// neighbours; θ: how fast that hold decays with distance from its plateau (1/s; 10/s falls to
// 37 % in 100 ms). Judgements in the spirit of Cohen & Massaro (1993) and of the
// articulatory phonetics they build on: lips of bilabials and labiodentals are obligatory
// (high α, short reach); the jaw of sibilants and labiodentals is tightly controlled; other
// consonants leave jaw and lips to the vowels; rounded vowels reach backward with their
// rounding (slow anticipatory θ), the classic anticipatory-rounding effect.
struct ClassDominance {
  std::array<Dominance, kA> dom;
  double plateau_fraction;  // of the half length
  double min_plateau_s;
};

ClassDominance class_dominance(const PhonemeInfo& p) {
  // Defaults: a consonant that leaves jaw and lips to its neighbours.
  ClassDominance c{{{{0.35f, 12, 12},    // jaw
                     {0.10f, 15, 15},    // rounding
                     {0.25f, 12, 12},    // spreading
                     {0.30f, 30, 30},    // closure (target 0: keeps the lips apart)
                     {0.30f, 30, 30}}},  // labiodental
                   0.4,
                   0.0};
  if (p.silence) {
    c.dom = {{{0.5f, 8, 8}, {0.4f, 8, 8}, {0.4f, 8, 8}, {0.5f, 10, 10}, {0.4f, 12, 12}}};
    c.plateau_fraction = 0.7;
    return c;
  }
  if (p.vowel) {
    const bool rounded = std::max(p.rounding, p.end_rounding) >= 0.4f;
    c.dom = {{{1.0f, 10, 10},
              rounded ? Dominance{1.0f, 5, 8} : Dominance{0.5f, 10, 10},
              {0.7f, 9, 9},
              {0.35f, 30, 30},
              {0.35f, 30, 30}}};
    c.plateau_fraction = 0.5;
    return c;
  }
  if (p.place == Place::kBilabial) {  // p b m m- (and β)
    c.dom = {{{0.55f, 14, 14}, {0.15f, 14, 14}, {0.2f, 14, 14}, {1.0f, 22, 22}, {0.6f, 30, 30}}};
    c.plateau_fraction = 0.6;
    c.min_plateau_s = 0.025;  // the lips stay shut at least ±25 ms around the centre
    return c;
  }
  if (p.place == Place::kLabiodental) {  // f v
    c.dom = {{{0.9f, 16, 16}, {0.2f, 14, 14}, {0.25f, 14, 14}, {0.6f, 30, 30}, {1.0f, 20, 20}}};
    c.plateau_fraction = 0.5;
    c.min_plateau_s = 0.02;
    return c;
  }
  if (p.place == Place::kLabiovelar) {  // w
    c.dom[1] = {1.0f, 6, 9};
    c.dom[2] = {0.5f, 10, 10};
    c.dom[0] = {0.5f, 12, 12};
    return c;
  }
  if (p.place == Place::kPostalveolar) {  // S Z tS dZ: protruded lips, closed jaw
    c.dom[0] = {0.8f, 14, 14};
    c.dom[1] = {0.75f, 8, 10};
    c.dom[2] = {0.4f, 12, 12};
    return c;
  }
  if (is_sibilant_alveolar(p)) {  // s z ts: jaw closed, lips free (low rounding dominance)
    c.dom[0] = {0.85f, 14, 14};
    c.dom[1] = {0.12f, 15, 15};
    c.dom[2] = {0.35f, 12, 12};
    return c;
  }
  if (p.place == Place::kDental) {  // T D: tongue between the teeth, jaw fairly closed
    c.dom[0] = {0.6f, 14, 14};
    c.dom[2] = {0.3f, 12, 12};
    return c;
  }
  if (p.manner == Manner::kApproximant && p.rounding >= 0.3f) {  // r: some rounding
    c.dom[1] = {0.5f, 10, 10};
    return c;
  }
  return c;
}

std::array<float, kA> targets_of(const PhonemeInfo& p, int stress, bool end) {
  float open = end ? p.end_openness : p.openness;
  if (p.vowel) open *= stress == 2 ? 1.1f : (stress == 1 ? 1.0f : 0.85f);
  return {std::min(open, 1.0f), end ? p.end_rounding : p.rounding, end ? p.end_spread : p.spread,
          p.closure ? 1.0f : (p.silence ? kRest[3] : 0.0f),
          p.place == Place::kLabiodental ? (p.manner == Manner::kApproximant ? 0.8f : 1.0f) : 0.0f};
}

std::vector<Segment> make_segments(std::span<const Phoneme> phonemes, float smoothness) {
  std::vector<Segment> out;
  out.reserve(phonemes.size() + 8);
  const float rate_scale = 1.0f / smoothness;
  for (const Phoneme& ph : phonemes) {
    const PhonemeInfo& info = phoneme_info(ph.symbol);
    const ClassDominance cd = class_dominance(info);
    auto push = [&](double start, double end, bool end_targets) {
      Segment s;
      s.centre = 0.5 * (start + end);
      const double half = std::max(0.0, 0.5 * (end - start));
      s.plateau = std::max(cd.plateau_fraction * half, std::min(cd.min_plateau_s, half + 0.01));
      if (info.silence) s.plateau = std::max(0.0, half - 0.06);
      s.target = targets_of(info, ph.stress, end_targets);
      s.dom = cd.dom;
      for (Dominance& d : s.dom) {
        d.before *= rate_scale;
        d.after *= rate_scale;
      }
      out.push_back(s);
    };
    if (info.manner == Manner::kDiphthong) {
      const double mid = 0.5 * (ph.start_s + ph.end_s);
      push(ph.start_s, mid, false);
      push(mid, ph.end_s, true);
    } else if (ph.event_s > ph.start_s + 1e-3 && ph.event_s < ph.end_s) {
      // A voiceless stop with its closure before the release: centred on the closure.
      push(ph.start_s, ph.event_s, false);
    } else {
      push(ph.start_s, ph.end_s, false);
    }
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const Segment& a, const Segment& b) { return a.centre < b.centre; });
  return out;
}

// Segments farther than this beyond their plateau contribute < α e^{-θ·0.6}: nothing.
constexpr double kReachS = 0.6;

// Segments sorted by centre; `max_plateau` the largest plateau among them. `first` is the
// caller's cursor (frames are evaluated in increasing t).
void evaluate(const std::vector<Segment>& segs, double max_plateau, double t, std::size_t& first,
              std::array<float, kA>& out) {
  // Advance past segments whose influence has ended for all later t.
  while (first < segs.size() && segs[first].centre + segs[first].plateau + kReachS < t) ++first;
  std::array<double, kA> num{}, den{};
  // A faint rest posture underneath keeps the mean defined far from every segment.
  for (std::size_t a = 0; a < kA; ++a) {
    num[a] = 1e-4 * kRest[a];
    den[a] = 1e-4;
  }
  for (std::size_t i = first; i < segs.size(); ++i) {
    const Segment& s = segs[i];
    if (s.centre - max_plateau - kReachS > t) break;  // no later segment reaches back to t
    const double tau = t - s.centre;
    const double dist = std::max(0.0, std::abs(tau) - s.plateau);
    if (dist > kReachS) continue;
    for (std::size_t a = 0; a < kA; ++a) {
      const Dominance& d = s.dom[a];
      const double D = d.alpha * std::exp(-(tau < 0.0 ? d.before : d.after) * dist);
      num[a] += D * s.target[a];
      den[a] += D;
    }
  }
  for (std::size_t a = 0; a < kA; ++a) out[a] = static_cast<float>(num[a] / den[a]);
}

// ------------------------------------------------------------------------------------------

Status validate_phonemes(std::span<const Phoneme> phonemes) {
  double prev_start = -1e300;
  for (std::size_t i = 0; i < phonemes.size(); ++i) {
    const Phoneme& p = phonemes[i];
    if (!std::isfinite(p.start_s) || !std::isfinite(p.end_s) || !std::isfinite(p.event_s) ||
        p.start_s > p.end_s || p.start_s < prev_start) {
      std::ostringstream msg;
      msg << "animation: phoneme #" << i << " \"" << p.symbol << "\" [" << p.start_s << ", "
          << p.end_s << "] is out of order or not finite";
      return Error(Errc::kInvalidArgument, msg.str());
    }
    prev_start = p.start_s;
  }
  return Status::Ok();
}

}  // namespace

namespace anim {
const std::array<const char*, kShapeCount>& shape_names() {
  static const std::array<const char*, kShapeCount> names = {
      "jawOpen",        "mouthClose",     "mouthFunnel",      "mouthPucker",      "mouthRollLower",
      "mouthUpperUp_L", "mouthUpperUp_R", "mouthLowerDown_L", "mouthLowerDown_R", "mouthPress_L",
      "mouthPress_R",   "mouthStretch_L", "mouthStretch_R",   "mouthSmile_L",     "mouthSmile_R",
      "eyeBlink_L",     "eyeBlink_R",     "eyeLookUp_L",      "eyeLookUp_R",      "eyeLookDown_L",
      "eyeLookDown_R",  "eyeLookIn_L",    "eyeLookIn_R",      "eyeLookOut_L",     "eyeLookOut_R",
      "eyeSquint_L",    "eyeSquint_R",    "eyeWide_L",        "eyeWide_R",        "browDown_L",
      "browDown_R",     "browInnerUp_L",  "browInnerUp_R",    "browOuterUp_L",    "browOuterUp_R",
      "cheekSquint_L",  "cheekSquint_R"};
  return names;
}
}  // namespace anim

uint32_t animation_frame_count(std::size_t audio_samples_16k) {
  return static_cast<uint32_t>((static_cast<uint64_t>(audio_samples_16k) * kAnimationFps) /
                               kSpeechSampleRate);
}

double articulation_centre_s(const Phoneme& p) {
  if (p.event_s > p.start_s + 1e-3 && p.event_s < p.end_s) return 0.5 * (p.start_s + p.event_s);
  return 0.5 * (p.start_s + p.end_s);
}

ArticulatoryTrack articulate(std::span<const Phoneme> phonemes, uint32_t frames, float smoothness) {
  ArticulatoryTrack track;
  track.frames = frames;
  track.values.resize(std::size_t{frames} * kA);
  const std::vector<Segment> segs = make_segments(phonemes, smoothness);
  double max_plateau = 0.0;
  for (const Segment& s : segs) max_plateau = std::max(max_plateau, s.plateau);
  std::size_t first = 0;
  std::array<float, kA> v{};
  for (uint32_t f = 0; f < frames; ++f) {
    evaluate(segs, max_plateau, f * kFrameS, first, v);
    std::copy(v.begin(), v.end(), track.values.begin() + std::ptrdiff_t{f} * kA);
  }
  return track;
}

std::vector<float> loudness_envelope(std::span<const float> audio, uint32_t frames) {
  std::vector<float> out(frames, 0.0f);
  if (frames == 0 || audio.empty()) return out;
  // Prefix sums of squares: each frame's window in O(1).
  std::vector<double> prefix(audio.size() + 1, 0.0);
  for (std::size_t i = 0; i < audio.size(); ++i) {
    prefix[i + 1] = prefix[i] + double{audio[i]} * audio[i];
  }
  constexpr long kHalf = kSpeechSampleRate / 40;  // 25 ms each side
  std::vector<double> rms(frames);
  for (uint32_t f = 0; f < frames; ++f) {
    const long c = std::lround(f * kFrameS * kSpeechSampleRate);
    const long b = std::max(0l, c - kHalf);
    const long e = std::min(static_cast<long>(audio.size()), c + kHalf);
    const double ms =
        e > b ? (prefix[static_cast<std::size_t>(e)] - prefix[static_cast<std::size_t>(b)]) /
                    static_cast<double>(e - b)
              : 0.0;
    rms[f] = std::sqrt(std::max(0.0, ms));
  }
  // Reference level: the 98th percentile of the frames' RMS (a robust peak).
  std::vector<double> sorted = rms;
  const std::size_t q = std::min<std::size_t>(frames - 1, (frames * 98) / 100);
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(q), sorted.end());
  const double peak = sorted[q];
  if (peak < 1e-3) return out;  // -60 dBFS: silence
  // Loudness ∝ amplitude^0.6 (Stevens' power law for loudness, intensity^0.3).
  std::vector<double> v(frames);
  for (uint32_t f = 0; f < frames; ++f) v[f] = std::min(1.0, std::pow(rms[f] / peak, 0.6));
  // Zero-phase smoothing: a one-pole low-pass forward, then backward.
  const double a = std::exp(-kFrameS / 0.02);
  for (uint32_t f = 1; f < frames; ++f) v[f] = a * v[f - 1] + (1.0 - a) * v[f];
  for (uint32_t f = frames - 1; f-- > 0;) v[f] = a * v[f + 1] + (1.0 - a) * v[f];
  for (uint32_t f = 0; f < frames; ++f) out[f] = static_cast<float>(v[f]);
  return out;
}

// ------------------------------------------------------------------------------------------
// Puppeteer.

Expected<Puppeteer> Puppeteer::create(const facekit::FaceModel& model) {
  Puppeteer sut;
  sut.names_ = model.expression_names();
  sut.identity_count_ = model.identity_count();
  const auto& names = anim::shape_names();
  sut.index_.resize(anim::kShapeCount);
  for (uint32_t s = 0; s < anim::kShapeCount; ++s) {
    auto idx = model.expression_index(names[s]);
    if (!idx.ok()) {
      return Error(Errc::kNotSupported,
                   std::string("animation: the face model has no blendshape \"") + names[s] +
                       "\" (" + model.dir() + ")");
    }
    sut.index_[s] = *idx;
  }
  // Landmark rows of the inner-lip pairs 61↔67, 62↔66, 63↔65: the gap is y_upper - y_lower.
  const auto& lm = model.landmarks();
  constexpr std::array<std::array<uint32_t, 2>, 3> kPairs = {{{61, 67}, {62, 66}, {63, 65}}};
  auto gap_of = [&](std::span<const float> xyz, std::size_t pair) {
    const uint32_t up = lm[kPairs[pair][0]], lo = lm[kPairs[pair][1]];
    return xyz[std::size_t{up} * 3 + 1] - xyz[std::size_t{lo} * 3 + 1];
  };
  for (std::size_t i = 0; i < 3; ++i) sut.neutral_gap_[i] = gap_of(model.neutral(), i);
  sut.identity_gap_.resize(std::size_t{sut.identity_count_} * 3);
  for (uint32_t k = 0; k < sut.identity_count_; ++k) {
    for (std::size_t i = 0; i < 3; ++i) {
      sut.identity_gap_[k * 3 + i] = gap_of(model.identity_basis(k), i);
    }
  }
  sut.expression_gap_.resize(sut.names_.size() * 3);
  for (uint32_t j = 0; j < sut.names_.size(); ++j) {
    for (std::size_t i = 0; i < 3; ++i) {
      sut.expression_gap_[j * 3 + i] = gap_of(model.expression_basis(j), i);
    }
  }
  const float* close = &sut.expression_gap_[sut.index_[anim::kMouthClose] * 3];
  for (std::size_t i = 0; i < 3; ++i) {
    if (!(close[i] < -1.0f)) {
      return Error(Errc::kNotSupported,
                   "animation: the model's mouthClose does not close the lips (inner-lip "
                   "gap change " +
                       std::to_string(close[i]) + " mm at weight 1)");
    }
  }
  return sut;
}

std::array<float, 3> Puppeteer::identity_gaps(std::span<const float> identity) const {
  std::array<double, 3> g = {neutral_gap_[0], neutral_gap_[1], neutral_gap_[2]};
  for (std::size_t k = 0; k < identity.size() && k < identity_count_; ++k) {
    for (std::size_t i = 0; i < 3; ++i) g[i] += double{identity[k]} * identity_gap_[k * 3 + i];
  }
  return {static_cast<float>(g[0]), static_cast<float>(g[1]), static_cast<float>(g[2])};
}

std::array<float, 3> Puppeteer::lip_gaps(std::span<const float> identity,
                                         std::span<const float> weights) const {
  std::array<float, 3> g = identity_gaps(identity);
  for (std::size_t j = 0; j < weights.size() && j < names_.size(); ++j) {
    if (weights[j] == 0.0f) continue;
    for (std::size_t i = 0; i < 3; ++i) g[i] += weights[j] * expression_gap_[j * 3 + i];
  }
  return g;
}

Expected<Animation> Puppeteer::animate(const Utterance& utterance, std::span<const float> identity,
                                       const SpeakerStyle& style, uint64_t seed) const {
  if (utterance.audio.frames() > 0 &&
      (utterance.audio.sample_rate != kSpeechSampleRate || utterance.audio.channels != 1)) {
    return Error(Errc::kInvalidArgument, "animation: audio must be 16 kHz mono, got " +
                                             std::to_string(utterance.audio.sample_rate) + " Hz, " +
                                             std::to_string(utterance.audio.channels) +
                                             " channels");
  }
  return animate(utterance.phonemes, utterance.audio.samples, identity, style, seed);
}

Expected<Animation> Puppeteer::animate(std::span<const Phoneme> phonemes,
                                       std::span<const float> audio,
                                       std::span<const float> identity, const SpeakerStyle& style,
                                       uint64_t seed) const {
  using namespace anim;
  if (!identity.empty() && identity.size() != identity_count_) {
    return Error(Errc::kInvalidArgument,
                 "animation: identity has " + std::to_string(identity.size()) +
                     " coefficients, the model " + std::to_string(identity_count_));
  }
  for (float c : identity) {
    if (!std::isfinite(c)) {
      return Error(Errc::kInvalidArgument, "animation: identity coefficient not finite");
    }
  }
  MT_RETURN_IF_ERROR(style.validate());
  MT_RETURN_IF_ERROR(validate_phonemes(phonemes));

  Animation out;
  out.frames = animation_frame_count(audio.size());
  out.channels = channels();
  out.weights.assign(std::size_t{out.frames} * out.channels, 0.0f);
  if (out.frames == 0) return out;

  const std::vector<float> loud = loudness_envelope(audio, out.frames);
  const ArticulatoryTrack track = articulate(phonemes, out.frames, style.smoothness);
  const std::array<float, 3> id_gap = identity_gaps(identity);

  // Style factors.
  const double amp = style.amplitude;
  const double jaw_pref = 1.0 + 0.2 * style.jaw_vs_lips;
  const double lip_pref = 1.0 - 0.2 * style.jaw_vs_lips;
  const double left = 1.0 + style.asymmetry, right = 1.0 - style.asymmetry;
  const double g_loud = style.loudness_gain;

  Rng mouth_rng(seed, Stream::kMouthIdle);
  const SlowNoise n_jaw(mouth_rng, 0.1, 0.5), n_smile(mouth_rng, 0.05, 0.3),
      n_press(mouth_rng, 0.05, 0.3);

  const uint32_t C = out.channels;
  const std::vector<uint32_t>& ix = index_;
  const float* close_gap = &expression_gap_[ix[kMouthClose] * 3];
  auto gaps_of = [&](const float* w) {
    std::array<float, 3> g = id_gap;
    for (uint32_t j = 0; j < C; ++j) {
      if (w[j] == 0.0f) continue;
      for (std::size_t i = 0; i < 3; ++i) g[i] += w[j] * expression_gap_[j * 3 + i];
    }
    return g;
  };

  for (uint32_t f = 0; f < out.frames; ++f) {
    float* w = &out.weights[std::size_t{f} * C];
    const double t = f * kFrameS;
    const double J = track.at(f, Articulator::kJaw);
    const double R = track.at(f, Articulator::kRounding);
    const double S = track.at(f, Articulator::kSpreading);
    const double Cl = track.at(f, Articulator::kClosure);
    const double L = track.at(f, Articulator::kLabiodental);
    const double k = smoothstep(0.2, 0.8, Cl);        // closure amount
    const double press = smoothstep(0.7, 0.95, Cl);   // lips pressed at full closure
    const double fo = std::clamp(J / 0.7, 0.0, 1.0);  // openness, normalised

    // Jaw: openness × loudness (animation.h, step 2), a little idle motion.
    const double jaw = 0.55 * J * (1.0 - 0.75 * L) * ((1.0 - g_loud) + g_loud * loud[f]);
    w[ix[kJawOpen]] = static_cast<float>(amp * jaw_pref * jaw + 0.006 * (1.0 + n_jaw.at(t)));
    const double lips = amp * lip_pref;
    const double open_lips = 1.0 - k;
    const double funnel = 0.7 * R * (0.25 + 0.75 * fo) * open_lips;
    const double pucker = 0.8 * R * (1.0 - 0.5 * fo);
    const double stretch = 0.3 * S * (1.0 - 0.5 * R);
    const double smile = 0.2 * S * (1.0 - 0.5 * R) + 0.012 * (1.0 + n_smile.at(t));
    const double lower_down = (0.3 * fo + 0.08 * S) * open_lips * (1.0 - L);
    const double upper_up = 0.12 * S * open_lips + 0.12 * L;
    const double roll_lower = 0.6 * L;
    const double pr = 0.3 * press + 0.01 * (1.0 + n_press.at(t));
    w[ix[kMouthFunnel]] = static_cast<float>(lips * funnel);
    w[ix[kMouthPucker]] = static_cast<float>(lips * pucker);
    w[ix[kMouthRollLower]] = static_cast<float>(lips * roll_lower);
    w[ix[kMouthStretchL]] = static_cast<float>(lips * stretch * left);
    w[ix[kMouthStretchR]] = static_cast<float>(lips * stretch * right);
    w[ix[kMouthSmileL]] = static_cast<float>(lips * smile * left);
    w[ix[kMouthSmileR]] = static_cast<float>(lips * smile * right);
    w[ix[kMouthLowerDownL]] = static_cast<float>(lips * lower_down * left);
    w[ix[kMouthLowerDownR]] = static_cast<float>(lips * lower_down * right);
    w[ix[kMouthUpperUpL]] = static_cast<float>(lips * upper_up * left);
    w[ix[kMouthUpperUpR]] = static_cast<float>(lips * upper_up * right);
    w[ix[kMouthPressL]] = static_cast<float>(pr * left);
    w[ix[kMouthPressR]] = static_cast<float>(pr * right);
    for (uint32_t s = kJawOpen; s <= kMouthSmileR; ++s) w[ix[s]] = std::clamp(w[ix[s]], 0.0f, 1.0f);

    // mouthClose (step 3): the weight that brings the widest gap to kClosedLipGapMm, × k.
    w[ix[kMouthClose]] = 0.0f;
    std::array<float, 3> g = gaps_of(w);
    double full = 0.0;
    for (std::size_t i = 0; i < 3; ++i) {
      full = std::max(full, (g[i] - kClosedLipGapMm) / -double{close_gap[i]});
    }
    double wc = std::clamp(k * full, 0.0, 1.0);
    for (std::size_t i = 0; i < 3; ++i) g[i] += static_cast<float>(wc * close_gap[i]);

    // Guard (step 4): no gap below kMinLipGapMm.
    for (int pass = 0; pass < 3; ++pass) {
      std::size_t worst = 0;
      for (std::size_t i = 1; i < 3; ++i) {
        if (g[i] < g[worst]) worst = i;
      }
      double need = kMinLipGapMm - g[worst];
      if (need <= 1e-6) break;
      // a) Take back mouthClose.
      const double back = std::min(wc, need / -double{close_gap[worst]});
      wc -= back;
      need -= back * -double{close_gap[worst]};
      // b) Scale down the other shapes that close this gap.
      if (need > 1e-6) {
        double closing = 0.0;
        for (uint32_t j = 0; j < C; ++j) {
          const float gj = expression_gap_[j * 3 + worst];
          if (j != ix[kMouthClose] && gj < 0.0f) closing += double{w[j]} * -gj;
        }
        const double keep = closing > 0.0 ? std::max(0.0, 1.0 - need / closing) : 1.0;
        for (uint32_t j = 0; j < C; ++j) {
          if (j != ix[kMouthClose] && expression_gap_[j * 3 + worst] < 0.0f) {
            w[j] = static_cast<float>(w[j] * keep);
          }
        }
        need -= closing * (1.0 - keep);
      }
      // c) Open the jaw (an identity whose lips overlap at rest).
      if (need > 1e-6) {
        const double per = expression_gap_[ix[kJawOpen] * 3 + worst];
        if (per > 0.0) {
          w[ix[kJawOpen]] = static_cast<float>(std::min(1.0, w[ix[kJawOpen]] + need / per));
        }
      }
      w[ix[kMouthClose]] = static_cast<float>(wc);
      g = gaps_of(w);
      w[ix[kMouthClose]] = 0.0f;
    }
    w[ix[kMouthClose]] = static_cast<float>(wc);
  }

  UpperFaceInput upper;
  upper.frames = out.frames;
  upper.phonemes = phonemes;
  upper.loudness = loud;
  upper.style = &style;
  upper.seed = seed;
  animate_upper_face(upper, index_, C, out.weights, out);

  for (float& v : out.weights) v = std::clamp(v, 0.0f, 1.0f);
  return out;
}

}  // namespace mt::talker
