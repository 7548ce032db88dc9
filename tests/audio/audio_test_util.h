// Helpers shared by the audio test suites: temporary folders, tone analysis, ALSA
// configuration files that define capture PCMs reading raw files (no sound card needed).
#pragma once

#include <gtest/gtest.h>
#include <stdlib.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>
#include <vector>

#include "mt/core/error.h"
#include "mt/hal/audio_source.h"

namespace mt::testing {

class TempDir {
 public:
  TempDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "mt-audio-XXXXXX").string();
    path_ = ::mkdtemp(tmpl.data());
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

inline std::vector<float> tone(double hz, int rate, std::size_t frames, int channels = 1,
                               double amplitude = 0.5) {
  std::vector<float> v(frames * static_cast<std::size_t>(channels));
  for (std::size_t i = 0; i < frames; ++i) {
    const float s = static_cast<float>(amplitude * std::sin(2 * std::numbers::pi * hz * i / rate));
    for (int c = 0; c < channels; ++c) v[i * static_cast<std::size_t>(channels) + c] = s;
  }
  return v;
}

// Frequency estimated from rising zero crossings of a mono signal.
inline double zero_crossing_hz(const std::vector<float>& mono, int rate) {
  int crossings = 0;
  for (std::size_t i = 1; i < mono.size(); ++i) crossings += (mono[i - 1] < 0 && mono[i] >= 0);
  return crossings * static_cast<double>(rate) / static_cast<double>(mono.size());
}

inline double rms(const std::vector<float>& v) {
  double s = 0;
  for (float x : v) s += static_cast<double>(x) * x;
  return v.empty() ? 0 : std::sqrt(s / static_cast<double>(v.size()));
}

// Reads `frames` frames (or until an error other than timeout/overrun), asserting contiguity.
struct Captured {
  std::vector<float> samples;
  std::vector<hal::AudioBlock> blocks;
  int overruns = 0;
  Status last = Status::Ok();
};

inline Captured capture(hal::AudioSource& sut, std::size_t frames, std::size_t block = 160,
                        int64_t timeout_ns = 2'000'000'000) {
  Captured c;
  const auto ch = static_cast<std::size_t>(sut.config().channels);
  std::vector<float> buf(block * ch);
  for (int guard = 0; c.samples.size() < frames * ch && guard < 100000; ++guard) {
    auto r = sut.read(buf, timeout_ns);
    if (!r.ok()) {
      if (r.error().code() == Errc::kOverrun) {
        ++c.overruns;
        continue;
      }
      c.last = r.error();
      break;
    }
    c.blocks.push_back(*r);
    c.samples.insert(c.samples.end(), buf.begin(), buf.begin() + static_cast<std::ptrdiff_t>(r->frames * ch));
  }
  return c;
}

// Writes raw interleaved samples as S16/S32/float little-endian.
inline void write_raw(const std::string& path, const std::vector<float>& samples,
                      const std::string& format) {
  std::ofstream f(path, std::ios::binary);
  for (float s : samples) {
    if (format == "s16") {
      const auto v = static_cast<int16_t>(std::lround(s * 32767.0f));
      f.write(reinterpret_cast<const char*>(&v), sizeof v);
    } else if (format == "s32") {
      const auto v = static_cast<int32_t>(std::llround(static_cast<double>(s) * 2147483647.0));
      f.write(reinterpret_cast<const char*>(&v), sizeof v);
    } else {
      f.write(reinterpret_cast<const char*>(&s), sizeof s);
    }
  }
}

// An ALSA configuration defining PCM `name` as a capture device that reads `infile` (raw
// samples in whatever format is negotiated) through the real alsa-lib `file` plugin, over the
// `null` plugin; plus `silent`, a plain null PCM.
inline void write_alsa_config(const std::string& path, const std::string& name,
                              const std::string& infile) {
  std::ofstream f(path);
  f << "pcm." << name << " {\n  type file\n  slave.pcm { type null }\n  file \"/dev/null\"\n"
    << "  infile \"" << infile << "\"\n  format \"raw\"\n}\n"
    << "pcm.silent { type null }\n";
}

}  // namespace mt::testing
