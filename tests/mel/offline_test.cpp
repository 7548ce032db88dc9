#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <numbers>
#include <random>
#include <vector>

#include "mt/inference/mel.h"

namespace mt::inference {
namespace {

constexpr float kFloor = -13.815511f;  // ln(1e-6)

std::vector<float> sine(double hz, double amplitude, int n, int rate = 16000) {
  std::vector<float> x(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    x[static_cast<size_t>(i)] =
        static_cast<float>(amplitude * std::sin(2.0 * std::numbers::pi * hz * i / rate));
  }
  return x;
}

std::vector<float> noise(int n, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> dist(-0.5f, 0.5f);
  std::vector<float> x(static_cast<size_t>(n));
  for (float& v : x) v = dist(rng);
  return x;
}

MelSpectrogram make_sut(const MelSettings& settings = {}) {
  auto sut = MelSpectrogram::create(settings);
  EXPECT_TRUE(sut.ok()) << sut.error().to_string();
  return std::move(sut).value();
}

TEST(MelSpectrogram, FrameCountIsEveryWindowInsideTheInput) {
  const MelSpectrogram sut = make_sut();
  EXPECT_EQ(sut.frame_count(0), 0);
  EXPECT_EQ(sut.frame_count(399), 0);
  EXPECT_EQ(sut.frame_count(400), 1);  // frame 0 needs samples -400 .. 399
  EXPECT_EQ(sut.frame_count(559), 1);
  EXPECT_EQ(sut.frame_count(560), 2);
  EXPECT_EQ(sut.frame_count(16000), 98);

  const auto frames = sut.compute(noise(16000, 1));
  ASSERT_TRUE(frames.ok());
  EXPECT_EQ(frames->n_mels, 80);
  EXPECT_EQ(frames->n_frames(), 98);
  EXPECT_EQ(frames->data.size(), 98u * 80u);
}

TEST(MelSpectrogram, EmptyInputGivesNoFrames) {
  const auto frames = make_sut().compute({});
  ASSERT_TRUE(frames.ok());
  EXPECT_EQ(frames->n_frames(), 0);
}

TEST(MelSpectrogram, SilenceGivesTheFloorInEveryBand) {
  const auto frames = make_sut().compute(std::vector<float>(8000, 0.0f));
  ASSERT_TRUE(frames.ok());
  for (float v : frames->data) EXPECT_FLOAT_EQ(v, kFloor);
}

class SineAtBandCentre : public ::testing::TestWithParam<int> {};

TEST_P(SineAtBandCentre, PutsItsEnergyInThatBand) {
  const int band = GetParam();
  const MelSpectrogram sut = make_sut();
  const double hz = sut.filterbank().centre_hz(band);

  const auto frames = sut.compute(sine(hz, 0.5, 16000));

  ASSERT_TRUE(frames.ok());
  for (int64_t t = 5; t < frames->n_frames(); t += 10) {  // frames whose window is all signal
    const auto f = frames->frame(t);
    const auto peak = std::max_element(f.begin(), f.end()) - f.begin();
    EXPECT_EQ(peak, band) << "frame " << t << " at " << hz << " Hz";
    for (int m = 0; m < 80; ++m) {
      if (std::abs(m - band) >= 6) {
        // Hann sidelobes: far bands are at least 50 dB (11.5 nepers of power) below.
        EXPECT_LT(f[static_cast<size_t>(m)], f[static_cast<size_t>(band)] - 11.5f)
            << "band " << m << " frame " << t;
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(LowToHigh, SineAtBandCentre, ::testing::Values(10, 25, 40, 55, 70, 78));

TEST(MelSpectrogram, SamplesBeforeTheStartAreZeros) {
  const MelSpectrogram sut = make_sut();
  const std::vector<float> x = noise(4000, 2);
  std::vector<float> delayed(800, 0.0f);  // 5 hops of silence in front
  delayed.insert(delayed.end(), x.begin(), x.end());

  const auto a = sut.compute(x);
  const auto b = sut.compute(delayed);

  ASSERT_TRUE(a.ok());
  ASSERT_TRUE(b.ok());
  ASSERT_EQ(b->n_frames(), a->n_frames() + 5);
  for (int64_t t = 0; t < a->n_frames(); ++t) {
    for (int m = 0; m < 80; ++m) {
      ASSERT_EQ(a->frame(t)[static_cast<size_t>(m)], b->frame(t + 5)[static_cast<size_t>(m)])
          << "frame " << t << " band " << m;
    }
  }
}

// The specification of mel.h evaluated directly in double: window, zero-padded centred
// buffer, O(n^2) DFT, closed-form triangles, ln(M + 1e-6).
std::vector<double> reference_frame(const std::vector<float>& x, int64_t t) {
  constexpr int kNfft = 1024, kWin = 800, kHop = 160, kMels = 80;
  std::vector<double> buf(kNfft, 0.0);
  for (int j = 0; j < kWin; ++j) {
    const int64_t s = t * kHop - kWin / 2 + j;
    const double sample = s >= 0 ? x[static_cast<size_t>(s)] : 0.0;
    const double w = 0.5 - 0.5 * std::cos(2.0 * std::numbers::pi * j / kWin);
    buf[static_cast<size_t>((kNfft - kWin) / 2 + j)] = sample * w;
  }
  std::vector<double> power(kNfft / 2 + 1);
  for (int k = 0; k <= kNfft / 2; ++k) {
    std::complex<double> acc = 0.0;
    for (int j = 0; j < kNfft; ++j) {
      const double angle = -2.0 * std::numbers::pi * ((j * k) % kNfft) / kNfft;
      acc += buf[static_cast<size_t>(j)] * std::complex<double>(std::cos(angle), std::sin(angle));
    }
    power[static_cast<size_t>(k)] = std::norm(acc);
  }
  auto mel = [](double f) { return 2595.0 * std::log10(1.0 + f / 700.0); };
  auto hz = [](double m) { return 700.0 * (std::pow(10.0, m / 2595.0) - 1.0); };
  std::vector<double> edges(kMels + 2);
  for (int i = 0; i < kMels + 2; ++i) {
    edges[static_cast<size_t>(i)] = hz(mel(55.0) + (mel(8000.0) - mel(55.0)) * i / (kMels + 1));
  }
  std::vector<double> out(kMels);
  for (size_t m = 0; m < kMels; ++m) {
    double acc = 0.0;
    for (int k = 0; k <= kNfft / 2; ++k) {
      const double f = 16000.0 * k / kNfft;
      const double down = (f - edges[m]) / (edges[m + 1] - edges[m]);
      const double up = (edges[m + 2] - f) / (edges[m + 2] - edges[m + 1]);
      acc += std::max(0.0, std::min(down, up)) * power[static_cast<size_t>(k)];
    }
    out[m] = std::log(acc + 1e-6);
  }
  return out;
}

TEST(MelSpectrogram, MatchesTheSpecificationComputedInDouble) {
  std::vector<float> x = noise(16000, 3);
  const std::vector<float> tone = sine(440.0, 0.3, 16000);
  for (size_t i = 0; i < x.size(); ++i) x[i] = 0.2f * x[i] + tone[i];

  const auto frames = make_sut().compute(x);

  ASSERT_TRUE(frames.ok());
  for (int64_t t : {0, 1, 2, 7, 50, 97}) {
    const std::vector<double> want = reference_frame(x, t);
    for (size_t m = 0; m < 80; ++m) {
      EXPECT_NEAR(frames->frame(t)[m], want[m], 1e-4) << "frame " << t << " band " << m;
    }
  }
}

TEST(MelSpectrogram, DoublingTheAmplitudeAddsLnFour) {
  const MelSpectrogram sut = make_sut();
  const std::vector<float> x = noise(8000, 4);
  std::vector<float> louder = x;
  for (float& v : louder) v *= 2.0f;

  const auto a = sut.compute(x);
  const auto b = sut.compute(louder);

  ASSERT_TRUE(a.ok());
  ASSERT_TRUE(b.ok());
  for (size_t i = 0; i < a->data.size(); ++i) {
    EXPECT_NEAR(b->data[i] - a->data[i], std::log(4.0f), 1e-3) << "value " << i;
  }
}

TEST(MelSpectrogram, RejectsNonFiniteSampleNamingItsIndex) {
  std::vector<float> x(2000, 0.1f);
  x[1234] = std::numeric_limits<float>::quiet_NaN();

  const auto frames = make_sut().compute(x);

  ASSERT_FALSE(frames.ok());
  EXPECT_EQ(frames.error().code(), Errc::kInvalidArgument);
  EXPECT_NE(frames.error().message().find("sample 1234"), std::string::npos)
      << frames.error().message();
}

}  // namespace
}  // namespace mt::inference
