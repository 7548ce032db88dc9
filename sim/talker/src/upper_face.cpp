// Upper face of the synthetic talker (animation.h, "Upper face"): blinks, brows, gaze and idle
// motion, driven by their own seeded processes and only loosely by the speech (stressed
// vowels and loudness peaks raise the brows).
//
// Numbers are judgements from the literature on spontaneous blinking and gaze in
// conversation: blink rates of 10-25 a minute while speaking and blink durations of
// 100-300 ms with the lid closing about twice as fast as it opens (e.g. Bentivoglio et al.,
// "Analysis of blink rate patterns in normal subjects", Movement Disorders 12(6), 1997;
// Kwon et al., "High-speed camera characterization of voluntary eye blinking kinematics",
// J. R. Soc. Interface 10, 2013), fixations of a few hundred ms to 2 s joined by saccades of
// 20-80 ms, and eyebrow raises that accompany pitch accents (Cavé et al., "About the
// relationship between eyebrow movements and F0 variations", ICSLP 1996).
#include <algorithm>
#include <cmath>

#include "anim_random.h"
#include "anim_shapes.h"

namespace mt::talker::anim {
namespace {

constexpr double kFrameS = 1.0 / kAnimationFps;

// Blink lid profile at τ seconds into a blink of duration d: closes in the first 25 % (fast),
// stays shut for 10 %, opens over the remaining 65 % (slower). Above half closed from 0.125 d
// to 0.675 d, i.e. for at least 55 ms of the shortest (100 ms) blink, so every blink shows in at
// least one 30 fps frame at ≥ 0.5.
double blink_profile(double tau, double d) {
  if (tau <= 0.0 || tau >= d) return 0.0;
  const double close = 0.25 * d, hold = 0.10 * d;
  if (tau < close) return smoothstep01(tau / close);
  if (tau < close + hold) return 1.0;
  return 1.0 - smoothstep01((tau - close - hold) / (d - close - hold));
}

// Raise / frown envelope: smooth rise, hold, smooth decay.
struct Envelope {
  double start = 0.0, rise = 0.15, hold = 0.0, decay = 0.35;
  double at(double t) const {
    const double x = t - start;
    if (x <= 0.0) return 0.0;
    if (x < rise) return smoothstep01(x / rise);
    if (x < rise + hold) return 1.0;
    if (x < rise + hold + decay) return 1.0 - smoothstep01((x - rise - hold) / decay);
    return 0.0;
  }
  double length() const { return rise + hold + decay; }
};

// Renders max(buffer[f], amount · env(t_f)) over the frames the envelope covers.
void render_max(const Envelope& env, double amount, std::vector<double>& buffer) {
  const auto frames = static_cast<int64_t>(buffer.size());
  const auto f0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(env.start / kFrameS)));
  const auto f1 = std::min<int64_t>(
      frames, static_cast<int64_t>(std::ceil((env.start + env.length()) / kFrameS)) + 1);
  for (int64_t f = f0; f < f1; ++f) {
    const double v = amount * env.at(static_cast<double>(f) * kFrameS);
    buffer[static_cast<std::size_t>(f)] = std::max(buffer[static_cast<std::size_t>(f)], v);
  }
}

void make_blinks(const SpeakerStyle& style, double duration, Rng& rng,
                 std::vector<BlinkEvent>& out) {
  const double p_double = style.double_blink_prob;
  // Doubles count as two blinks: the renewal process fires at rate / (1 + p_double).
  const double mean_interval = 60.0 * (1.0 + p_double) / style.blink_rate_per_min;
  constexpr double kShape = 3.0;  // gamma intervals: CV 0.58, no very short gaps
  auto draw_duration = [&](double scale) {
    const double d = style.blink_duration_s * scale * std::exp(0.15 * rng.normal());
    return std::clamp(d, 0.105, 0.295);
  };
  double t = rng.uniform(0.0, mean_interval);  // the process is already running at t = 0
  while (t < duration) {
    BlinkEvent b;
    b.start_s = t;
    b.duration_s = draw_duration(1.0);
    b.peak = static_cast<float>(rng.uniform(0.95, 1.0));
    out.push_back(b);
    double end = b.start_s + b.duration_s;
    if (rng.chance(p_double)) {
      BlinkEvent second;
      second.start_s = end + rng.uniform(0.0, 0.08);
      second.duration_s = draw_duration(0.9);
      second.peak = static_cast<float>(rng.uniform(0.9, 1.0));
      second.second_of_double = true;
      out.push_back(second);
      end = second.start_s + second.duration_s;
    }
    t = end + std::max(0.25, rng.gamma(kShape, mean_interval / kShape) - b.duration_s);
  }
}

struct Gaze {
  double h = 0.0, v = 0.0;
};

Gaze draw_gaze_target(const SpeakerStyle& style, Rng& rng) {
  Gaze g;
  if (rng.chance(0.75)) {  // on the listener, give or take
    g.h = 0.12 * style.gaze_spread * rng.normal();
    g.v = -0.03 + 0.08 * style.gaze_spread * rng.normal();
  } else {  // a glance aside or down (thinking, looking away while speaking)
    g.h = (rng.chance(0.5) ? 1.0 : -1.0) * rng.uniform(0.2, 0.5) * style.gaze_spread;
    g.v = -0.08 + 0.15 * style.gaze_spread * rng.normal();
  }
  g.h = std::clamp(g.h, -0.6, 0.6);
  g.v = std::clamp(g.v, -0.45, 0.35);
  return g;
}

void make_saccades(const SpeakerStyle& style, double duration, Rng& rng,
                   std::vector<SaccadeEvent>& out, Gaze& initial) {
  initial = draw_gaze_target(style, rng);
  Gaze cur = initial;
  const double mean = style.fixation_mean_s;
  constexpr double kShape = 2.5;
  // The first fixation is already under way at t = 0.
  double t = rng.uniform(0.0, 1.0) * std::clamp(rng.gamma(kShape, mean / kShape), 0.3, 2.0);
  while (t < duration) {
    Gaze next = draw_gaze_target(style, rng);
    const double dist = std::hypot(next.h - cur.h, next.v - cur.v);
    SaccadeEvent s;
    s.start_s = t;
    // Main sequence: bigger saccades last longer (20-80 ms).
    s.duration_s = std::clamp(0.025 + 0.09 * dist, 0.025, 0.08);
    s.from_h = static_cast<float>(cur.h);
    s.from_v = static_cast<float>(cur.v);
    s.to_h = static_cast<float>(next.h);
    s.to_v = static_cast<float>(next.v);
    out.push_back(s);
    cur = next;
    t += s.duration_s + std::clamp(rng.gamma(kShape, mean / kShape), 0.3, 2.0);
  }
}

}  // namespace

void animate_upper_face(const UpperFaceInput& in, std::span<const uint32_t> index,
                        uint32_t channels, std::span<float> weights, Animation& out) {
  const SpeakerStyle& style = *in.style;
  const uint32_t frames = in.frames;
  const double duration = frames * kFrameS;
  auto put = [&](uint32_t f, Shape s, double v) {
    weights[std::size_t{f} * channels + index[s]] = static_cast<float>(v);
  };

  // --- Blinks.
  Rng blink_rng(in.seed, Stream::kBlink);
  make_blinks(style, duration, blink_rng, out.blinks);
  std::vector<double> blink_l(frames, 0.0), blink_r(frames, 0.0);
  for (const BlinkEvent& b : out.blinks) {
    // Nearly symmetric: each eye's peak within 4 % of the blink's.
    auto jitter = [&] { return std::clamp(0.02 * blink_rng.normal(), -0.04, 0.04); };
    const double pl = std::min(1.0, b.peak * (1.0 + jitter()));
    const double pr = std::min(1.0, b.peak * (1.0 + jitter()));
    const auto f0 = std::max<int64_t>(0, static_cast<int64_t>(std::floor(b.start_s / kFrameS)));
    const auto f1 = std::min<int64_t>(
        frames, static_cast<int64_t>(std::ceil((b.start_s + b.duration_s) / kFrameS)) + 1);
    for (int64_t f = f0; f < f1; ++f) {
      const double w = blink_profile(static_cast<double>(f) * kFrameS - b.start_s, b.duration_s);
      const auto i = static_cast<std::size_t>(f);
      blink_l[i] = std::max(blink_l[i], pl * w);
      blink_r[i] = std::max(blink_r[i], pr * w);
    }
  }

  // --- Gaze.
  Rng gaze_rng(in.seed, Stream::kGaze);
  Gaze initial;
  make_saccades(style, duration, gaze_rng, out.saccades, initial);
  const SlowNoise drift_h(gaze_rng, 0.15, 0.6), drift_v(gaze_rng, 0.15, 0.6);

  // --- Brows.
  Rng brow_rng(in.seed, Stream::kBrow);
  const double expr = style.brow_expressiveness;
  std::vector<double> inner(frames, 0.0), outer(frames, 0.0), frown(frames, 0.0);
  auto add_raise = [&](BrowEvent::Kind kind, const Envelope& env, double amount) {
    const double outer_ratio = brow_rng.uniform(0.5, 1.0);
    render_max(env, amount, inner);
    render_max(env, amount * outer_ratio, outer);
    out.brows.push_back({kind, env.start, env.length(), static_cast<float>(amount)});
  };
  auto loud_at = [&](double t) -> double {
    if (in.loudness.empty()) return 0.0;
    const auto f = static_cast<std::size_t>(
        std::clamp(std::lround(t / kFrameS), 0l, static_cast<long>(frames) - 1));
    return f < in.loudness.size() ? in.loudness[f] : 0.0;
  };
  // Tied to primary-stressed vowels (pitch accents), more likely and larger when loud.
  for (const Phoneme& p : in.phonemes) {
    if (p.stress != 2 || p.start_s >= duration) continue;
    const double loud = loud_at(0.5 * (p.start_s + p.end_s));
    const double prob = std::min(0.95, style.brow_stress_prob * (0.7 + 0.6 * loud));
    if (!brow_rng.chance(prob)) continue;
    Envelope env;
    env.start = p.start_s - 0.1;
    env.rise = 0.15;
    env.hold = std::max(0.05, p.end_s - p.start_s);
    env.decay = brow_rng.uniform(0.3, 0.45);
    add_raise(BrowEvent::Kind::kStressRaise, env,
              expr * brow_rng.uniform(0.15, 0.32) * (0.75 + 0.4 * loud));
  }
  // Loudness peaks: local maxima over ±0.33 s above 0.9, at least 1.5 s apart.
  double last_peak = -1e9;
  for (uint32_t f = 0; f < frames && f < in.loudness.size(); ++f) {
    const float v = in.loudness[f];
    if (v < 0.9f) continue;
    bool is_max = true;
    for (int64_t g = std::max<int64_t>(0, int64_t{f} - 10);
         g <= std::min<int64_t>(int64_t{frames} - 1, int64_t{f} + 10) && is_max; ++g) {
      if (in.loudness[static_cast<std::size_t>(g)] > v) is_max = false;
    }
    const double t = f * kFrameS;
    if (!is_max || t - last_peak < 1.5) continue;
    last_peak = t;
    if (!brow_rng.chance(0.3)) continue;
    Envelope env;
    env.start = t - 0.15;
    env.hold = brow_rng.uniform(0.05, 0.3);
    add_raise(BrowEvent::Kind::kLoudnessRaise, env, expr * brow_rng.uniform(0.1, 0.25));
  }
  // Random raises (about 2.5 a minute) and small frowns (about 0.8 a minute).
  for (double t = brow_rng.exponential(24.0); t < duration; t += brow_rng.exponential(24.0)) {
    Envelope env;
    env.start = t;
    env.rise = brow_rng.uniform(0.12, 0.25);
    env.hold = brow_rng.uniform(0.1, 0.8);
    env.decay = brow_rng.uniform(0.3, 0.6);
    add_raise(BrowEvent::Kind::kRandomRaise, env, expr * brow_rng.uniform(0.08, 0.25));
  }
  for (double t = brow_rng.exponential(75.0); t < duration; t += brow_rng.exponential(75.0)) {
    Envelope env;
    env.start = t;
    env.rise = 0.25;
    env.hold = brow_rng.uniform(0.3, 1.5);
    env.decay = 0.4;
    const double amount = expr * brow_rng.uniform(0.06, 0.2);
    render_max(env, amount, frown);
    out.brows.push_back(
        {BrowEvent::Kind::kFrown, env.start, env.length(), static_cast<float>(amount)});
  }
  std::sort(out.brows.begin(), out.brows.end(),
            [](const BrowEvent& a, const BrowEvent& b) { return a.start_s < b.start_s; });

  // --- Idle: slow noise on brows, squint and cheeks (shared by both sides, plus a little
  // of each side's own).
  Rng idle_rng(in.seed, Stream::kIdle);
  const SlowNoise n_brow(idle_rng, 0.05, 0.3), n_squint(idle_rng, 0.04, 0.25),
      n_cheek(idle_rng, 0.04, 0.25), n_down(idle_rng, 0.03, 0.2), n_side_l(idle_rng, 0.1, 0.4),
      n_side_r(idle_rng, 0.1, 0.4);

  const double left = 1.0 + 1.5 * style.asymmetry, right = 1.0 - 1.5 * style.asymmetry;
  std::size_t next_saccade = 0;
  Gaze from = initial;
  for (uint32_t f = 0; f < frames; ++f) {
    const double t = f * kFrameS;
    // Gaze: the fixation in force at t, or the saccade under way.
    while (next_saccade < out.saccades.size() &&
           out.saccades[next_saccade].start_s + out.saccades[next_saccade].duration_s <= t) {
      from = {out.saccades[next_saccade].to_h, out.saccades[next_saccade].to_v};
      ++next_saccade;
    }
    Gaze g = from;
    if (next_saccade < out.saccades.size() && out.saccades[next_saccade].start_s < t) {
      const SaccadeEvent& s = out.saccades[next_saccade];
      const double a = smoothstep01((t - s.start_s) / s.duration_s);
      g.h = s.from_h + a * (s.to_h - s.from_h);
      g.v = s.from_v + a * (s.to_v - s.from_v);
    }
    g.h += 0.012 * drift_h.at(t);
    g.v += 0.010 * drift_v.at(t);
    put(f, kEyeLookOutL, std::max(0.0, g.h));
    put(f, kEyeLookInR, std::max(0.0, g.h));
    put(f, kEyeLookInL, std::max(0.0, -g.h));
    put(f, kEyeLookOutR, std::max(0.0, -g.h));
    put(f, kEyeLookUpL, std::max(0.0, g.v));
    put(f, kEyeLookUpR, std::max(0.0, g.v));
    put(f, kEyeLookDownL, std::max(0.0, -g.v));
    put(f, kEyeLookDownR, std::max(0.0, -g.v));
    // Lids follow a downward gaze a little.
    const double lid = 0.15 * std::max(0.0, -g.v);
    put(f, kEyeBlinkL, blink_l[f] + lid * (1.0 - blink_l[f]));
    put(f, kEyeBlinkR, blink_r[f] + lid * (1.0 - blink_r[f]));

    const double nb = n_brow.at(t), sl = n_side_l.at(t), sr = n_side_r.at(t);
    const double base_inner = 0.03 + 0.025 * nb, base_outer = 0.02 + 0.02 * nb;
    put(f, kBrowInnerUpL, (base_inner + 0.006 * sl + inner[f]) * left);
    put(f, kBrowInnerUpR, (base_inner + 0.006 * sr + inner[f]) * right);
    put(f, kBrowOuterUpL, (base_outer + 0.005 * sl + outer[f]) * left);
    put(f, kBrowOuterUpR, (base_outer + 0.005 * sr + outer[f]) * right);
    const double down = 0.015 + 0.015 * n_down.at(t) + frown[f];
    put(f, kBrowDownL, down * left);
    put(f, kBrowDownR, down * right);
    const double squint = 0.05 + 0.035 * n_squint.at(t) + 0.3 * frown[f];
    put(f, kEyeSquintL, squint + 0.005 * sl);
    put(f, kEyeSquintR, squint + 0.005 * sr);
    const double wide = 0.25 * inner[f];
    put(f, kEyeWideL, wide * left);
    put(f, kEyeWideR, wide * right);
    const double cheek = 0.03 + 0.025 * n_cheek.at(t);
    put(f, kCheekSquintL, cheek * left);
    put(f, kCheekSquintR, cheek * right);
  }
}

}  // namespace mt::talker::anim
