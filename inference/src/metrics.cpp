#include "mt/inference/metrics.h"

#include <algorithm>
#include <cmath>

namespace mt::inference {
namespace {

constexpr std::array<std::pair<int, int>, 4> kEyePairs = {{{37, 41}, {38, 40}, {43, 47}, {44, 46}}};

float dist(std::span<const float> m, uint32_t a, uint32_t b) {
  const float dx = m[3 * a] - m[3 * b], dy = m[3 * a + 1] - m[3 * b + 1],
              dz = m[3 * a + 2] - m[3 * b + 2];
  return std::sqrt(dx * dx + dy * dy + dz * dz);
}

}  // namespace

double eyelid_aperture(std::span<const float> mesh, std::span<const uint32_t, 68> lm) {
  double s = 0;
  for (auto [a, b] : kEyePairs)
    s += dist(mesh, lm[static_cast<size_t>(a)], lm[static_cast<size_t>(b)]);
  return s / static_cast<double>(kEyePairs.size());
}

int count_blinks(std::span<const double> ratio, double close, double reopen) {
  int n = 0;
  bool armed = true;
  for (double r : ratio) {
    if (armed && r < close) {
      ++n;
      armed = false;
    } else if (!armed && r > reopen) {
      armed = true;
    }
  }
  return n;
}

MetricAccumulator::MetricAccumulator(uint32_t vertex_count, std::vector<uint32_t> lip_vertices,
                                     std::vector<float> upper_face_mask,
                                     std::array<uint32_t, 68> landmarks)
    : v_(vertex_count),
      lips_(std::move(lip_vertices)),
      upper_(std::move(upper_face_mask)),
      landmarks_(landmarks),
      sd_sum_(vertex_count, 0.0) {}

void MetricAccumulator::add(std::span<const float> pred, std::span<const float> truth,
                            std::span<const float> templ) {
  const size_t stride = size_t{v_} * 3;
  const size_t t = pred.size() / stride;
  std::vector<double> mean(stride, 0.0), sq(stride, 0.0);
  std::vector<double> ratio(t);
  const double a0 = eyelid_aperture(templ, landmarks_);
  for (size_t f = 0; f < t; ++f) {
    const auto p = pred.subspan(f * stride, stride);
    const auto g = truth.subspan(f * stride, stride);
    double lip_max = 0, vsum = 0;
    std::vector<float> err(v_);
    for (uint32_t v = 0; v < v_; ++v) {
      const float dx = p[3 * v] - g[3 * v], dy = p[3 * v + 1] - g[3 * v + 1],
                  dz = p[3 * v + 2] - g[3 * v + 2];
      err[v] = std::sqrt(dx * dx + dy * dy + dz * dz);
      vsum += err[v];
    }
    for (uint32_t i : lips_) lip_max = std::max(lip_max, double{err[i]});
    lip_sum_ += lip_max;
    vertex_sum_ += vsum / v_;
    for (size_t k = 0; k < stride; ++k) mean[k] += p[k];
    ratio[f] = eyelid_aperture(p, landmarks_) / a0;
  }
  if (t > 0) {
    for (double& m : mean) m /= static_cast<double>(t);
    for (size_t f = 0; f < t; ++f) {
      const auto p = pred.subspan(f * stride, stride);
      for (size_t k = 0; k < stride; ++k) {
        const double d = p[k] - mean[k];
        sq[k] += d * d;
      }
    }
    for (uint32_t v = 0; v < v_; ++v)
      sd_sum_[v] += std::sqrt((sq[3 * v] + sq[3 * v + 1] + sq[3 * v + 2]) / static_cast<double>(t));
  }
  frames_ += static_cast<int64_t>(t);
  blinks_ += count_blinks(ratio);
  ++sequences_;
}

MetricResult MetricAccumulator::result(const MetricAccumulator& truth) const {
  MetricResult r;
  r.frames = frames_;
  r.blinks = blinks_;
  const double n = static_cast<double>(std::max<int64_t>(frames_, 1));
  r.lip_error_mm = lip_sum_ / n;
  r.vertex_error_mm = vertex_sum_ / n;
  double sum = 0;
  int64_t count = 0;
  const double so = static_cast<double>(std::max<int64_t>(sequences_, 1));
  const double st = static_cast<double>(std::max<int64_t>(truth.sequences_, 1));
  for (uint32_t v = 0; v < v_; ++v) {
    const double gt = truth.sd_sum_[v] / st;
    if (upper_[v] > 0.5f && gt > 1e-3) {
      sum += (sd_sum_[v] / so) / gt;
      ++count;
    }
  }
  if (count > 0) r.upper_face_std_ratio = sum / static_cast<double>(count);
  if (truth.blinks_ > 0)
    r.blink_rate_ratio = static_cast<double>(blinks_) / static_cast<double>(truth.blinks_);
  return r;
}

double mouth_opening(std::span<const float> mesh, std::span<const uint32_t, 68> landmarks) {
  return dist(mesh, landmarks[62], landmarks[66]);
}

std::vector<double> loudness_db(std::span<const float> audio, int sample_rate, int fps,
                                int64_t frames) {
  std::vector<double> out;
  out.reserve(static_cast<size_t>(std::max<int64_t>(frames, 0)));
  const int64_t half = sample_rate / fps / 2;
  const int64_t n = static_cast<int64_t>(audio.size());
  for (int64_t t = 0; t < frames; ++t) {
    const int64_t c = t * sample_rate / fps;
    const int64_t a = std::max<int64_t>(0, c - half), b = std::min<int64_t>(n, c + half);
    double e = 0;
    for (int64_t i = a; i < b; ++i) e += double{audio[static_cast<size_t>(i)]} * audio[static_cast<size_t>(i)];
    const double rms = b > a ? std::sqrt(e / static_cast<double>(b - a)) : 0.0;
    out.push_back(std::max(-100.0, 20.0 * std::log10(std::max(rms, 1e-12))));
  }
  return out;
}

MouthFollowsSound mouth_follows_sound(std::span<const double> opening,
                                      std::span<const double> loudness, double speech_db,
                                      double silence_db) {
  MouthFollowsSound r;
  const size_t n = std::min(opening.size(), loudness.size());
  if (n == 0) return r;
  const double top = *std::max_element(loudness.begin(), loudness.begin() + static_cast<long>(n));
  double so = 0, sl = 0;
  for (size_t i = 0; i < n; ++i) {
    if (loudness[i] >= top - speech_db) {
      r.open_speech_mm += opening[i];
      ++r.speech_frames;
    } else if (loudness[i] < top - silence_db) {
      r.open_silence_mm += opening[i];
      ++r.silence_frames;
    }
    so += opening[i];
    sl += loudness[i];
  }
  if (r.speech_frames > 0) r.open_speech_mm /= static_cast<double>(r.speech_frames);
  if (r.silence_frames > 0) r.open_silence_mm /= static_cast<double>(r.silence_frames);
  const double mo = so / static_cast<double>(n), ml = sl / static_cast<double>(n);
  double cov = 0, vo = 0, vl = 0;
  for (size_t i = 0; i < n; ++i) {
    cov += (opening[i] - mo) * (loudness[i] - ml);
    vo += (opening[i] - mo) * (opening[i] - mo);
    vl += (loudness[i] - ml) * (loudness[i] - ml);
  }
  r.correlation = vo > 0 && vl > 0 ? cov / std::sqrt(vo * vl) : 0.0;
  return r;
}

MetricResult mean_results(std::span<const MetricResult> rs) {
  MetricResult m;
  if (rs.empty()) return m;
  double std_sum = 0, blink_sum = 0;
  int std_n = 0, blink_n = 0;
  for (const MetricResult& r : rs) {
    m.lip_error_mm += r.lip_error_mm;
    m.vertex_error_mm += r.vertex_error_mm;
    m.blinks += r.blinks;
    m.frames = r.frames;
    if (r.upper_face_std_ratio) {
      std_sum += *r.upper_face_std_ratio;
      ++std_n;
    }
    if (r.blink_rate_ratio) {
      blink_sum += *r.blink_rate_ratio;
      ++blink_n;
    }
  }
  const double n = static_cast<double>(rs.size());
  m.lip_error_mm /= n;
  m.vertex_error_mm /= n;
  m.blinks = static_cast<int64_t>(std::lround(static_cast<double>(m.blinks) / n));
  if (std_n > 0) m.upper_face_std_ratio = std_sum / std_n;
  if (blink_n > 0) m.blink_rate_ratio = blink_sum / blink_n;
  return m;
}

// ---------------------------------------------------------------- lips on aligned phones

namespace {

enum class LipClass { kNone, kBilabial, kOpenVowel, kRounded, kSpread, kLabiodental };

LipClass lip_class(const std::string& phone) {
  static const std::array<std::pair<const char*, LipClass>, 16> kTable = {{
      {"p", LipClass::kBilabial},   {"b", LipClass::kBilabial},   {"m", LipClass::kBilabial},
      {"aa", LipClass::kOpenVowel}, {"ae", LipClass::kOpenVowel}, {"ah", LipClass::kOpenVowel},
      {"ao", LipClass::kOpenVowel}, {"aw", LipClass::kOpenVowel}, {"ay", LipClass::kOpenVowel},
      {"uw", LipClass::kRounded},   {"ow", LipClass::kRounded},   {"w", LipClass::kRounded},
      {"iy", LipClass::kSpread},    {"eh", LipClass::kSpread},
      {"f", LipClass::kLabiodental}, {"v", LipClass::kLabiodental},
  }};
  for (const auto& [name, c] : kTable)
    if (phone == name) return c;
  return LipClass::kNone;
}

// Frames [first, last] whose time t / fps lies in [start, end); the nearest frame to the
// middle when none does. Unclamped.
std::pair<int64_t, int64_t> frames_of(double start, double end, int fps) {
  const int64_t first = static_cast<int64_t>(std::ceil(start * fps - 1e-9));
  const int64_t last = static_cast<int64_t>(std::ceil(end * fps - 1e-9)) - 1;
  if (last >= first) return {first, last};
  const int64_t mid = static_cast<int64_t>(std::lround(0.5 * (start + end) * fps));
  return {mid, mid};
}

std::optional<double> mean_of(const std::vector<double>& v) {
  if (v.empty()) return std::nullopt;
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

}  // namespace

LipShape lip_shape(std::span<const float> mesh, std::span<const uint32_t, 68> lm) {
  LipShape s;
  s.gap_mm = std::min({dist(mesh, lm[61], lm[67]), dist(mesh, lm[62], lm[66]),
                       dist(mesh, lm[63], lm[65])});
  s.opening_mm = dist(mesh, lm[62], lm[66]);
  s.width_mm = dist(mesh, lm[48], lm[54]);
  return s;
}

void LipCheckAccumulator::add(std::span<const LipShape> frames, int fps,
                              std::span<const PhoneSpan> phones) {
  const int64_t n = static_cast<int64_t>(frames.size());
  frames_ += n;
  if (n == 0 || fps <= 0) return;
  const auto clamp = [&](int64_t t) { return std::clamp<int64_t>(t, 0, n - 1); };
  // Smallest gap over frames [a, b] (clamped), largest gap, mean of a field.
  const auto min_gap = [&](int64_t a, int64_t b) {
    double m = frames[static_cast<size_t>(clamp(a))].gap_mm;
    for (int64_t t = clamp(a); t <= clamp(b); ++t) m = std::min(m, frames[static_cast<size_t>(t)].gap_mm);
    return m;
  };
  const auto max_gap = [&](int64_t a, int64_t b) {
    double m = frames[static_cast<size_t>(clamp(a))].gap_mm;
    for (int64_t t = clamp(a); t <= clamp(b); ++t) m = std::max(m, frames[static_cast<size_t>(t)].gap_mm);
    return m;
  };
  const auto mean = [&](int64_t a, int64_t b, double LipShape::*field) {
    double s = 0;
    for (int64_t t = clamp(a); t <= clamp(b); ++t) s += frames[static_cast<size_t>(t)].*field;
    return s / static_cast<double>(clamp(b) - clamp(a) + 1);
  };
  for (const PhoneSpan& p : phones) {
    const LipClass c = lip_class(p.phone);
    if (p.phone == "sil" || p.end_s <= p.start_s) continue;
    const auto [first, last] = frames_of(p.start_s, p.end_s, fps);
    if (first > n - 1 || last < 0) continue;  // outside the frames: not measured
    ++phones_;
    switch (c) {
      case LipClass::kBilabial: {
        const double gap = min_gap(first - 1, last + 1);
        bilabial_gap_.push_back(gap);
        if (gap <= options_.closed_mm) {
          ++low_gap_;
          const auto [wa, wb] = frames_of(p.start_s - options_.release_window_s,
                                          p.end_s + options_.release_window_s, fps);
          if (max_gap(wa, wb) >= options_.closed_mm + options_.release_mm) ++closed_;
        }
        break;
      }
      case LipClass::kOpenVowel: open_.push_back(mean(first, last, &LipShape::opening_mm)); break;
      case LipClass::kRounded: rounded_.push_back(mean(first, last, &LipShape::width_mm)); break;
      case LipClass::kSpread: spread_.push_back(mean(first, last, &LipShape::width_mm)); break;
      case LipClass::kLabiodental: fv_.push_back(min_gap(first - 1, last + 1)); break;
      case LipClass::kNone: break;
    }
  }
}

LipCheck LipCheckAccumulator::result() const {
  LipCheck r;
  r.frames = frames_;
  r.phones = phones_;
  r.bilabials = static_cast<int64_t>(bilabial_gap_.size());
  r.closed = closed_;
  r.low_gap = low_gap_;
  r.open_vowels = static_cast<int64_t>(open_.size());
  r.rounded = static_cast<int64_t>(rounded_.size());
  r.spread = static_cast<int64_t>(spread_.size());
  r.fv = static_cast<int64_t>(fv_.size());
  if (r.bilabials > 0) {
    r.closure_rate = static_cast<double>(closed_) / static_cast<double>(r.bilabials);
    r.low_gap_rate = static_cast<double>(low_gap_) / static_cast<double>(r.bilabials);
    std::vector<double> g = bilabial_gap_;
    std::sort(g.begin(), g.end());
    const size_t h = g.size() / 2;
    r.gap_median_mm = g.size() % 2 ? g[h] : 0.5 * (g[h - 1] + g[h]);
  }
  r.open_vowel_mm = mean_of(open_);
  if (r.open_vowel_mm && r.gap_median_mm) r.contrast_mm = *r.open_vowel_mm - *r.gap_median_mm;
  r.rounded_width_mm = mean_of(rounded_);
  r.spread_width_mm = mean_of(spread_);
  if (r.rounded_width_mm && r.spread_width_mm && *r.spread_width_mm > 0)
    r.rounding_ratio = *r.rounded_width_mm / *r.spread_width_mm;
  r.fv_gap_mm = mean_of(fv_);
  if (r.fv_gap_mm && r.open_vowel_mm && *r.open_vowel_mm > 0)
    r.fv_open_ratio = *r.fv_gap_mm / *r.open_vowel_mm;
  return r;
}

LipCheck lip_check(std::span<const LipShape> frames, int fps, std::span<const PhoneSpan> phones,
                   const LipCheckOptions& options) {
  LipCheckAccumulator acc(options);
  acc.add(frames, fps, phones);
  return acc.result();
}

}  // namespace mt::inference
