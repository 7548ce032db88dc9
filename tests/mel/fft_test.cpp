#include "mt/inference/fft.h"

#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <numbers>
#include <random>
#include <vector>

namespace mt::inference {
namespace {

// O(n^2) reference: X[k] = sum_j x[j] exp(-2 pi i j k / n), in double.
std::vector<std::complex<double>> naive_dft(const std::vector<float>& x) {
  const size_t n = x.size();
  std::vector<std::complex<double>> out(n / 2 + 1);
  for (size_t k = 0; k <= n / 2; ++k) {
    std::complex<double> acc = 0.0;
    for (size_t j = 0; j < n; ++j) {
      const double angle =
          -2.0 * std::numbers::pi * static_cast<double>((j * k) % n) / static_cast<double>(n);
      acc += static_cast<double>(x[j]) * std::complex<double>(std::cos(angle), std::sin(angle));
    }
    out[k] = acc;
  }
  return out;
}

class RealFftSize : public ::testing::TestWithParam<int> {};

TEST_P(RealFftSize, MatchesNaiveDft) {
  const int n = GetParam();
  auto sut = RealFft::create(n);
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  std::mt19937 rng(1234u + static_cast<unsigned>(n));
  std::uniform_real_distribution<float> dist(-1.0f, 1.0f);
  std::vector<float> x(static_cast<size_t>(n));
  for (float& v : x) v = dist(rng);

  std::vector<std::complex<float>> got(static_cast<size_t>(sut->bins()));
  sut->forward(x, got);
  const auto want = naive_dft(x);

  // float error of a radix-2 FFT grows like log2(n) * eps * sqrt(n) * rms(x).
  const double tol = 1e-5 * std::sqrt(static_cast<double>(n)) * std::log2(2.0 * n);
  ASSERT_EQ(got.size(), want.size());
  for (size_t k = 0; k < want.size(); ++k) {
    EXPECT_NEAR(got[k].real(), want[k].real(), tol) << "bin " << k;
    EXPECT_NEAR(got[k].imag(), want[k].imag(), tol) << "bin " << k;
  }
}

INSTANTIATE_TEST_SUITE_P(PowersOfTwo, RealFftSize,
                         ::testing::Values(2, 4, 8, 16, 32, 64, 256, 1024, 2048));

TEST(RealFft, PureCosineLandsInItsBin) {
  constexpr int kN = 1024;
  auto sut = RealFft::create(kN);
  ASSERT_TRUE(sut.ok());
  std::vector<float> x(kN);
  for (int j = 0; j < kN; ++j) {
    x[static_cast<size_t>(j)] =
        static_cast<float>(std::cos(2.0 * std::numbers::pi * 37.0 * j / kN));
  }
  std::vector<std::complex<float>> out(static_cast<size_t>(sut->bins()));
  sut->forward(x, out);
  for (size_t k = 0; k < out.size(); ++k) {
    const double expected = k == 37 ? kN / 2.0 : 0.0;
    EXPECT_NEAR(std::abs(out[k]), expected, 1e-2) << "bin " << k;
  }
}

TEST(RealFft, RejectsSizeThatIsNotAPowerOfTwo) {
  for (int n : {0, 1, 3, 1000, -8}) {
    auto sut = RealFft::create(n);
    ASSERT_FALSE(sut.ok()) << n;
    EXPECT_EQ(sut.error().code(), Errc::kInvalidArgument);
    EXPECT_NE(sut.error().message().find(std::to_string(n)), std::string::npos)
        << sut.error().message();
  }
}

}  // namespace
}  // namespace mt::inference
