#include "mt/talker/speaker_style.h"

#include <cmath>
#include <iomanip>
#include <sstream>

#include "anim_random.h"

namespace mt::talker {
namespace {

struct Field {
  const char* name;
  float SpeakerStyle::*member;
  float lo, hi;
};

// The documented ranges of speaker_style.h, in declaration order.
constexpr Field kFields[] = {
    {"amplitude", &SpeakerStyle::amplitude, 0.75f, 1.25f},
    {"smoothness", &SpeakerStyle::smoothness, 0.75f, 1.35f},
    {"asymmetry", &SpeakerStyle::asymmetry, -0.06f, 0.06f},
    {"jaw_vs_lips", &SpeakerStyle::jaw_vs_lips, -1.0f, 1.0f},
    {"loudness_gain", &SpeakerStyle::loudness_gain, 0.4f, 0.8f},
    {"blink_rate_per_min", &SpeakerStyle::blink_rate_per_min, 13.0f, 20.0f},
    {"blink_duration_s", &SpeakerStyle::blink_duration_s, 0.14f, 0.25f},
    {"double_blink_prob", &SpeakerStyle::double_blink_prob, 0.0f, 0.2f},
    {"brow_expressiveness", &SpeakerStyle::brow_expressiveness, 0.6f, 1.3f},
    {"brow_stress_prob", &SpeakerStyle::brow_stress_prob, 0.3f, 0.75f},
    {"fixation_mean_s", &SpeakerStyle::fixation_mean_s, 0.6f, 1.3f},
    {"gaze_spread", &SpeakerStyle::gaze_spread, 0.6f, 1.3f},
};

}  // namespace

SpeakerStyle SpeakerStyle::random(uint64_t seed) {
  anim::Rng rng(seed, anim::Stream::kStyle);
  SpeakerStyle s;
  for (const Field& f : kFields) {
    s.*f.member = static_cast<float>(rng.uniform(f.lo, f.hi));
  }
  // The double-blink chance: most people rarely, a few often.
  s.double_blink_prob = static_cast<float>(0.03 + 0.12 * rng.uniform());
  return s;
}

Status SpeakerStyle::validate() const {
  for (const Field& f : kFields) {
    const float v = this->*f.member;
    if (!std::isfinite(v) || v < f.lo || v > f.hi) {
      std::ostringstream msg;
      msg << "speaker style: " << f.name << " = " << v << " is outside [" << f.lo << ", " << f.hi
          << "]";
      return Error(Errc::kInvalidArgument, msg.str());
    }
  }
  return Status::Ok();
}

std::string SpeakerStyle::to_json() const {
  std::ostringstream out;
  out << std::setprecision(9) << "{";
  bool first = true;
  for (const Field& f : kFields) {
    out << (first ? "" : ",") << "\"" << f.name << "\":" << this->*f.member;
    first = false;
  }
  out << "}";
  return out.str();
}

}  // namespace mt::talker
