#include "mt/sim/signal.h"

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <numbers>
#include <sstream>
#include <vector>

namespace mt::sim {
namespace {

// splitmix64 finaliser: a counter-based generator, so noise is a function of position.
uint64_t mix(uint64_t x) {
  x += 0x9e3779b97f4a7c15ull;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ull;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebull;
  return x ^ (x >> 31);
}

double unit(uint64_t h) { return static_cast<double>(h >> 11) * (1.0 / 9007199254740992.0); }

void write_all_channels(float* out, std::size_t f, int channels, float v) {
  for (int c = 0; c < channels; ++c) out[f * static_cast<std::size_t>(channels) + c] = v;
}

class Sine final : public Signal {
 public:
  Sine(double hz, double amplitude) : hz_(hz), amplitude_(amplitude) {}
  void render(float* out, std::size_t frames, int rate, int channels, uint64_t pos) const override {
    for (std::size_t f = 0; f < frames; ++f) {
      // Phase from the integer position modulo one period keeps precision over hours.
      const double t = static_cast<double>((pos + f) % static_cast<uint64_t>(rate)) / rate;
      write_all_channels(out, f, channels,
                         static_cast<float>(amplitude_ * std::sin(2 * std::numbers::pi * hz_ * t)));
    }
  }
  std::string describe() const override {
    std::ostringstream o;
    o << "tone:" << hz_;  // as written: tone:440, tone:1e+09
    return o.str();
  }
  Status check_rate(int rate) const override {
    const double nyquist = rate / 2.0;
    if (hz_ < nyquist) return Status::Ok();
    std::ostringstream o;
    o << describe() << ": " << hz_ << " Hz is not below the Nyquist frequency " << nyquist
      << " Hz of " << rate << " Hz audio (allowed: above 0, below " << nyquist << " Hz)";
    return Error(Errc::kInvalidArgument, o.str());
  }

 private:
  double hz_, amplitude_;
};

class Silence final : public Signal {
 public:
  void render(float* out, std::size_t frames, int, int channels, uint64_t) const override {
    for (std::size_t i = 0; i < frames * static_cast<std::size_t>(channels); ++i) out[i] = 0.0f;
  }
  std::string describe() const override { return "silence"; }
};

class Noise final : public Signal {
 public:
  Noise(uint64_t seed, double amplitude) : seed_(seed), amplitude_(amplitude) {}
  void render(float* out, std::size_t frames, int, int channels, uint64_t pos) const override {
    for (std::size_t f = 0; f < frames; ++f) {
      const double u = unit(mix(seed_ * 0x100000001b3ull ^ (pos + f)));
      write_all_channels(out, f, channels, static_cast<float>(amplitude_ * (2 * u - 1)));
    }
  }
  std::string describe() const override { return "noise:" + std::to_string(seed_); }

 private:
  uint64_t seed_;
  double amplitude_;
};

class Babble final : public Signal {
 public:
  explicit Babble(uint64_t seed) : seed_(seed), pitch_hz_(90 + 130 * unit(mix(seed ^ 0xabcdef))) {}

  void render(float* out, std::size_t frames, int rate, int channels, uint64_t pos) const override {
    for (std::size_t f = 0; f < frames; ++f) {
      const uint64_t p = pos + f;
      const double t = static_cast<double>(p) / rate;
      const double env = envelope(t);
      // Sawtooth buzz; phase from the integer position for long-run precision.
      const double period = rate / pitch_hz_;
      const double phase = std::fmod(static_cast<double>(p), period) / period;
      const double buzz = 2 * phase - 1;
      const double breath = 0.05 * (2 * unit(mix(seed_ ^ p)) - 1);
      write_all_channels(out, f, channels, static_cast<float>(0.4 * env * (buzz + breath)));
    }
  }
  std::string describe() const override { return "babble:" + std::to_string(seed_); }

 private:
  // Phrases of 1..3 s and pauses of 0.3..1 s on a 4-second grid cell; syllables at 3..8 Hz.
  double envelope(double t) const {
    const auto cell = static_cast<uint64_t>(t / 4.0);
    const double in_cell = t - 4.0 * static_cast<double>(cell);
    const uint64_t h = mix(seed_ * 31 + cell);
    const double pause = 0.3 + 0.7 * unit(h);
    const double phrase = 1.0 + 2.0 * unit(mix(h));
    if (in_cell < pause || in_cell > pause + phrase) return 0.0;
    const double syl_hz = 3.0 + 5.0 * unit(mix(h + 1));
    const double s = std::sin(std::numbers::pi * syl_hz * (in_cell - pause));
    return s * s;
  }
  uint64_t seed_;
  double pitch_hz_;
};

bool parse_double(const std::string& s, double* out) {
  if (s.empty()) return false;
  char* end = nullptr;
  *out = std::strtod(s.c_str(), &end);
  return end && *end == '\0' && std::isfinite(*out);
}

// Digits only; false for anything else, including a value beyond 2^64 - 1 (strtoull would
// clamp it to 2^64 - 1 without a word).
bool parse_u64(const std::string& s, uint64_t* out) {
  const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), *out);
  return !s.empty() && ec == std::errc() && p == s.data() + s.size();
}

}  // namespace

Status Signal::check_rate(int) const { return Status::Ok(); }

std::unique_ptr<Signal> make_sine(double hz, double amplitude) {
  return std::make_unique<Sine>(hz, amplitude);
}
std::unique_ptr<Signal> make_silence() { return std::make_unique<Silence>(); }
std::unique_ptr<Signal> make_noise(uint64_t seed, double amplitude) {
  return std::make_unique<Noise>(seed, amplitude);
}
std::unique_ptr<Signal> make_babble(uint64_t seed) { return std::make_unique<Babble>(seed); }

Expected<std::unique_ptr<Signal>> parse_signal(const std::string& spec) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  for (;;) {
    const std::size_t colon = spec.find(':', start);
    parts.push_back(spec.substr(start, colon - start));
    if (colon == std::string::npos) break;
    start = colon + 1;
  }
  auto bad = [&](const std::string& why) {
    return Error(Errc::kInvalidArgument,
                 "signal '" + spec + "': " + why +
                     " (expected tone:HZ[:AMPLITUDE], silence, noise[:SEED] or babble[:SEED])");
  };
  const std::string& kind = parts[0];
  if (kind == "tone" || kind == "sine") {
    double hz = 0, amp = 0.5;
    if (parts.size() < 2 || parts.size() > 3 || !parse_double(parts[1], &hz) || hz <= 0) {
      return bad("needs a positive frequency");
    }
    if (parts.size() == 3 && (!parse_double(parts[2], &amp) || amp < 0 || amp > 1)) {
      return bad("amplitude must be within 0..1");
    }
    return make_sine(hz, amp);
  }
  if (kind == "silence" && parts.size() == 1) return make_silence();
  if (kind == "noise" || kind == "babble") {
    uint64_t seed = 1;
    const std::string range = "(0.." + std::to_string(std::numeric_limits<uint64_t>::max()) + ")";
    if (parts.size() > 2) return bad("seed must be a whole number " + range);
    if (parts.size() == 2 && !parse_u64(parts[1], &seed)) {
      const bool digits = !parts[1].empty() &&
                          parts[1].find_first_not_of("0123456789") == std::string::npos;
      return bad(digits ? "seed " + parts[1] + " is out of range " + range
                        : "seed must be a whole number " + range);
    }
    return kind == "noise" ? make_noise(seed) : make_babble(seed);
  }
  return bad("unknown signal");
}

}  // namespace mt::sim
