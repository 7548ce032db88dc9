#include <gtest/gtest.h>

#include <functional>
#include <ostream>
#include <string>

#include "mt/inference/mel.h"

namespace mt::inference {
namespace {

TEST(MelSettings, DefaultsAreTheSpecification) {
  const MelSettings sut;
  EXPECT_EQ(sut.sample_rate, 16000);
  EXPECT_EQ(sut.n_fft, 1024);
  EXPECT_EQ(sut.win_length, 800);
  EXPECT_EQ(sut.hop, 160);
  EXPECT_EQ(sut.n_mels, 80);
  EXPECT_EQ(sut.f_min, 55.0);
  EXPECT_EQ(sut.f_max, 8000.0);
  EXPECT_EQ(sut.log_offset, 1e-6);
  EXPECT_EQ(sut.lookahead_samples(), 400);  // 25 ms
  EXPECT_TRUE(validate(sut).ok());
}

TEST(MelSettings, JsonCarriesEverySettingAndConvention) {
  const std::string json = MelSettings{}.to_json();
  for (const char* part :
       {"\"sample_rate\":16000", "\"n_fft\":1024", "\"win_length\":800", "\"hop\":160",
        "\"n_mels\":80", "\"f_min\":55", "\"f_max\":8000",
        "\"log_offset\":", "\"window\":\"hann_periodic\"", "\"mel_scale\":\"htk\"",
        "\"norm\":\"none\"", "\"power\":2", "\"padding\":\"zeros_left\""}) {
    EXPECT_NE(json.find(part), std::string::npos) << part << " missing from " << json;
  }
}

struct BadCase {
  const char* name;
  std::function<void(MelSettings&)> edit;
  const char* must_mention;  // the field and its bad value
};

void PrintTo(const BadCase& c, std::ostream* os) { *os << c.name; }

class BadMelSettings : public ::testing::TestWithParam<BadCase> {};

TEST_P(BadMelSettings, AreRejectedNamingTheValue) {
  MelSettings settings;
  GetParam().edit(settings);

  const Status status = validate(settings);
  auto offline = MelSpectrogram::create(settings);
  auto streaming = StreamingMel::create(settings);

  ASSERT_FALSE(status.ok());
  EXPECT_EQ(status.code(), Errc::kInvalidArgument);
  EXPECT_NE(status.error().message().find(GetParam().must_mention), std::string::npos)
      << status.error().message();
  ASSERT_FALSE(offline.ok());
  EXPECT_EQ(offline.error().message(), status.error().message());
  ASSERT_FALSE(streaming.ok());
  EXPECT_EQ(streaming.error().message(), status.error().message());
}

INSTANTIATE_TEST_SUITE_P(
    EachField, BadMelSettings,
    ::testing::Values(
        BadCase{"NfftNotPowerOfTwo", [](MelSettings& s) { s.n_fft = 1000; }, "n_fft 1000"},
        BadCase{"NfftBelowWindow", [](MelSettings& s) { s.n_fft = 512; },
                "n_fft 512 is smaller than win_length 800"},
        BadCase{"HopZero", [](MelSettings& s) { s.hop = 0; }, "hop 0"},
        BadCase{"HopNegative", [](MelSettings& s) { s.hop = -160; }, "hop -160"},
        BadCase{"NoMels", [](MelSettings& s) { s.n_mels = 0; }, "n_mels 0"},
        BadCase{"FmaxAboveNyquist", [](MelSettings& s) { s.f_max = 9000.0; }, "f_max 9000"},
        BadCase{"FminNotBelowFmax", [](MelSettings& s) { s.f_min = 8000.0; }, "f_min 8000"},
        BadCase{"FminNegative", [](MelSettings& s) { s.f_min = -1.0; }, "f_min -1"},
        BadCase{"SampleRateZero", [](MelSettings& s) { s.sample_rate = 0; }, "sample_rate 0"},
        BadCase{"WindowOdd", [](MelSettings& s) { s.win_length = 801; }, "win_length 801"},
        BadCase{"LogOffsetZero", [](MelSettings& s) { s.log_offset = 0.0; }, "log_offset 0"},
        BadCase{"TooManyMels", [](MelSettings& s) { s.n_mels = 400; }, "n_mels 400 is too many"}),
    [](const ::testing::TestParamInfo<BadCase>& param_info) {
      return std::string(param_info.param.name);
    });

}  // namespace
}  // namespace mt::inference
