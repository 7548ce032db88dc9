// Shared helpers of the animation tests: the real face model, synthetic phoneme lists and
// audio, people, and an independent measurement of the inner-lip gap from the model's bases.
#pragma once

#include <gtest/gtest.h>

#include <cmath>
#include <memory>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "mt/facekit/face_model.h"
#include "mt/talker/animation.h"
#include "mt/talker/phonemes.h"
#include "mt/talker/speech.h"

namespace mt::talker::testing {

// The shared face model, loaded once; nullptr when ../shared/facekit is absent.
inline const facekit::FaceModel* face_model() {
  static const std::unique_ptr<facekit::FaceModel> model =
      []() -> std::unique_ptr<facekit::FaceModel> {
    auto dir = facekit::find_facekit_dir("");
    if (!dir.ok()) return nullptr;
    auto m = facekit::FaceModel::load(*dir);
    if (!m.ok()) return nullptr;
    return std::make_unique<facekit::FaceModel>(std::move(m).value());
  }();
  return model.get();
}

inline const Puppeteer* animator() {
  static const std::optional<Puppeteer> sut = []() -> std::optional<Puppeteer> {
    if (face_model() == nullptr) return std::nullopt;
    auto a = Puppeteer::create(*face_model());
    if (!a.ok()) return std::nullopt;
    return std::move(a).value();
  }();
  return sut ? &*sut : nullptr;
}

#define MT_REQUIRE_FACE_MODEL()                                                \
  do {                                                                         \
    if (::mt::talker::testing::animator() == nullptr) {                        \
      GTEST_SKIP() << "no face model (../shared/facekit or MT_FACEKIT) found"; \
    }                                                                          \
  } while (0)

// {symbol, duration in s, stress}.
struct Seg {
  std::string symbol;
  double duration;
  int stress = 0;
};

// A contiguous phoneme list from segments, starting at 0.
inline std::vector<Phoneme> phonemes_of(const std::vector<Seg>& segs) {
  std::vector<Phoneme> out;
  double t = 0.0;
  for (const Seg& s : segs) {
    Phoneme p;
    p.symbol = s.symbol;
    p.start_s = t;
    p.end_s = t + s.duration;
    p.event_s = t;
    p.stress = s.stress;
    out.push_back(p);
    t = p.end_s;
  }
  return out;
}

// Independent measurement: the three signed inner-lip gaps (61-67, 62-66, 63-65) of the face
// with `identity` posed with `weights`, straight from the model's arrays.
inline std::array<double, 3> measured_gaps(const facekit::FaceModel& m,
                                           const std::vector<float>& identity,
                                           std::span<const float> weights) {
  const auto& lm = m.landmarks();
  auto y = [&](uint32_t landmark) {
    const std::size_t row = std::size_t{lm[landmark]} * 3 + 1;
    double v = m.neutral()[row];
    for (uint32_t k = 0; k < identity.size(); ++k) v += identity[k] * m.identity_basis(k)[row];
    for (uint32_t j = 0; j < weights.size(); ++j) {
      if (weights[j] != 0.0f) v += weights[j] * m.expression_basis(j)[row];
    }
    return v;
  };
  return {y(61) - y(67), y(62) - y(66), y(63) - y(65)};
}

inline std::vector<float> random_identity(uint64_t seed, uint32_t n = 100) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> normal(0.0f, 1.0f);
  std::vector<float> c(n);
  for (float& v : c) v = normal(rng);
  return c;
}

inline uint32_t channel(const std::string& name) {
  const auto& names = animator()->channel_names();
  for (uint32_t i = 0; i < names.size(); ++i) {
    if (names[i] == name) return i;
  }
  ADD_FAILURE() << "no channel " << name;
  return 0;
}

inline std::vector<float> track(const Animation& a, const std::string& name) {
  const uint32_t c = channel(name);
  std::vector<float> out(a.frames);
  for (uint32_t f = 0; f < a.frames; ++f) out[f] = a.weights[std::size_t{f} * a.channels + c];
  return out;
}

inline double pearson(const std::vector<double>& x, const std::vector<double>& y) {
  const std::size_t n = std::min(x.size(), y.size());
  double mx = 0, my = 0;
  for (std::size_t i = 0; i < n; ++i) {
    mx += x[i];
    my += y[i];
  }
  mx /= static_cast<double>(n);
  my /= static_cast<double>(n);
  double sxy = 0, sxx = 0, syy = 0;
  for (std::size_t i = 0; i < n; ++i) {
    sxy += (x[i] - mx) * (y[i] - my);
    sxx += (x[i] - mx) * (x[i] - mx);
    syy += (y[i] - my) * (y[i] - my);
  }
  return sxy / std::sqrt(sxx * syy + 1e-30);
}

// Speech-like audio for synthetic phonemes: a 140 Hz buzz whose level follows the class
// (stressed vowels loudest, then vowels, voiced and voiceless consonants; silent pauses and
// voiceless stop closures), with 10 ms ramps.
inline std::vector<float> audio_for(const std::vector<Phoneme>& phonemes) {
  const double end = phonemes.empty() ? 0.0 : phonemes.back().end_s;
  std::vector<float> audio(static_cast<std::size_t>(end * kSpeechSampleRate), 0.0f);
  for (const Phoneme& p : phonemes) {
    const PhonemeInfo& info = phoneme_info(p.symbol);
    double level = 0.0;
    if (info.vowel) {
      level = p.stress == 2 ? 0.35 : 0.2;
    } else if (info.silence || (info.manner == Manner::kStop && !info.voiced)) {
      level = 0.0;
    } else {
      level = info.voiced ? 0.06 : 0.025;
    }
    const auto b = static_cast<std::size_t>(p.start_s * kSpeechSampleRate);
    const auto e = std::min(audio.size(), static_cast<std::size_t>(p.end_s * kSpeechSampleRate));
    for (std::size_t i = b; i < e; ++i) {
      const double ramp = std::min({1.0, (i - b) / 160.0, (e - i) / 160.0});
      audio[i] = static_cast<float>(level * ramp * std::sin(2.0 * M_PI * 140.0 * i / 16000.0));
    }
  }
  return audio;
}

}  // namespace mt::talker::testing
