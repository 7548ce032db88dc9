#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <optional>
#include <vector>

#include "mt/inference/mel.h"

namespace mt::inference {
namespace {

TEST(HtkMelScale, MatchesFormulaAndInverts) {
  EXPECT_DOUBLE_EQ(hz_to_mel_htk(0.0), 0.0);
  EXPECT_NEAR(hz_to_mel_htk(700.0), 2595.0 * std::log10(2.0), 1e-9);
  EXPECT_NEAR(hz_to_mel_htk(1000.0), 999.985, 1e-3);  // the scale's usual anchor: ~1000 mel
  for (double hz : {55.0, 440.0, 3000.0, 8000.0}) {
    EXPECT_NEAR(mel_to_hz_htk(hz_to_mel_htk(hz)), hz, 1e-9);
  }
}

class DefaultFilterbank : public ::testing::Test {
 protected:
  void SetUp() override {
    auto fb = MelFilterbank::create(settings_);
    ASSERT_TRUE(fb.ok()) << fb.error().to_string();
    sut_.emplace(std::move(fb).value());
  }
  MelSettings settings_;
  std::optional<MelFilterbank> sut_;
};

TEST_F(DefaultFilterbank, HasEightyBandsOverTheHalfSpectrum) {
  EXPECT_EQ(sut_->n_mels(), 80);
  EXPECT_EQ(sut_->n_bins(), 513);
  EXPECT_DOUBLE_EQ(sut_->bin_hz(1), 16000.0 / 1024.0);
}

TEST_F(DefaultFilterbank, EdgesAreEquallySpacedHtkMels) {
  const double lo = 2595.0 * std::log10(1.0 + 55.0 / 700.0);
  const double hi = 2595.0 * std::log10(1.0 + 8000.0 / 700.0);
  for (int m = 0; m < 80; ++m) {
    const double centre_mel = lo + (hi - lo) * (m + 1) / 81.0;
    const double centre_hz = 700.0 * (std::pow(10.0, centre_mel / 2595.0) - 1.0);
    EXPECT_NEAR(sut_->centre_hz(m), centre_hz, 1e-9) << "band " << m;
    if (m > 0) {
      EXPECT_DOUBLE_EQ(sut_->lower_hz(m), sut_->centre_hz(m - 1));
    }
  }
}

TEST_F(DefaultFilterbank, WeightsAreNonNegativeTrianglesAtMostOne) {
  for (int m = 0; m < 80; ++m) {
    float peak = 0.0f;
    for (int k = 0; k < 513; ++k) {
      const float w = sut_->weight(m, k);
      EXPECT_GE(w, 0.0f);
      EXPECT_LE(w, 1.0f);
      peak = std::max(peak, w);
      // The closed form of mel.h, "Filters".
      const double f = sut_->bin_hz(k);
      const double down = (f - sut_->lower_hz(m)) / (sut_->centre_hz(m) - sut_->lower_hz(m));
      const double up = (sut_->upper_hz(m) - f) / (sut_->upper_hz(m) - sut_->centre_hz(m));
      EXPECT_NEAR(w, std::max(0.0, std::min(down, up)), 1e-6) << "band " << m << " bin " << k;
    }
    EXPECT_GT(peak, 0.0f) << "band " << m << " is empty";
  }
}

TEST_F(DefaultFilterbank, EachBandPeaksAtTheBinNearestItsCentre) {
  for (int m = 0; m < 80; ++m) {
    int argmax = 0;
    for (int k = 1; k < 513; ++k) {
      if (sut_->weight(m, k) > sut_->weight(m, argmax)) argmax = k;
    }
    EXPECT_LE(std::abs(sut_->bin_hz(argmax) - sut_->centre_hz(m)), sut_->bin_hz(1)) << "band " << m;
  }
}

TEST_F(DefaultFilterbank, CoversFminToFmaxAndNothingElse) {
  EXPECT_DOUBLE_EQ(sut_->lower_hz(0), 55.0);
  EXPECT_DOUBLE_EQ(sut_->upper_hz(79), 8000.0);
  for (int k = 0; k < 513; ++k) {
    const double f = sut_->bin_hz(k);
    double sum = 0.0;
    for (int m = 0; m < 80; ++m) sum += sut_->weight(m, k);
    if (f <= 55.0 || f >= 8000.0) {
      EXPECT_EQ(sum, 0.0) << "bin " << k << " at " << f << " Hz";
    } else if (f >= sut_->centre_hz(0) && f <= sut_->centre_hz(79)) {
      // Neighbouring triangles share edges, so inside they add up to one.
      EXPECT_NEAR(sum, 1.0, 1e-6) << "bin " << k << " at " << f << " Hz";
    } else {
      EXPECT_GT(sum, 0.0) << "bin " << k << " at " << f << " Hz";
    }
  }
}

TEST_F(DefaultFilterbank, ApplyIsTheWeightedSum) {
  std::vector<float> power(513);
  for (size_t k = 0; k < power.size(); ++k) power[k] = static_cast<float>(1 + k % 7);
  std::vector<float> out(80);
  sut_->apply(power, out);
  for (int m = 0; m < 80; ++m) {
    double want = 0.0;
    for (int k = 0; k < 513; ++k) want += sut_->weight(m, k) * power[static_cast<size_t>(k)];
    EXPECT_NEAR(out[static_cast<size_t>(m)], want, 1e-4 * (1.0 + want)) << "band " << m;
  }
}

}  // namespace
}  // namespace mt::inference
