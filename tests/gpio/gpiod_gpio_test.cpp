// libgpiod back end: opening errors run everywhere; what needs a GPIO chip skips without one.
// The back end's lines, debounce and active-low are covered by the conformance suite.
#include "mt/hal/gpiod_gpio.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <string>

namespace mt::test {
namespace {

using hal::GpiodChip;

bool chip0_present() { return ::access("/dev/gpiochip0", F_OK) == 0; }

TEST(GpiodChipOpen, UnknownChipNameIsNotFoundNamingIt) {
  auto sut = GpiodChip::open("gpiochip-meshtalk-absent");

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("gpiochip-meshtalk-absent"), std::string::npos)
      << sut.error().message();
}

TEST(GpiodChipOpen, MissingPathIsNotFoundNamingIt) {
  auto sut = GpiodChip::open("/dev/gpiochip-meshtalk-absent");

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("/dev/gpiochip-meshtalk-absent"), std::string::npos)
      << sut.error().message();
}

TEST(GpiodChipOpen, PathThatIsNoGpioChipIsNotFoundSayingSo) {
  auto sut = GpiodChip::open("/dev/null");

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kNotFound);
  EXPECT_NE(sut.error().message().find("'/dev/null' is not a GPIO chip"), std::string::npos)
      << sut.error().message();
}

TEST(GpiodChipOpen, ErrorNamesTheLibgpiodCall) {
  auto sut = GpiodChip::open("gpiochip-meshtalk-absent");

  ASSERT_FALSE(sut.ok());
  EXPECT_NE(sut.error().message().find("gpiod_chip_open_lookup"), std::string::npos)
      << sut.error().message();
}

TEST(GpiodChipOpen, EmptyNameIsInvalidArgument) {
  auto sut = GpiodChip::open("");

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kInvalidArgument);
}

// Read-only checks on a present chip: they open it and request nothing.
TEST(GpiodChipHardware, OpensTheSameChipByNameAndByPath) {
  if (!chip0_present()) GTEST_SKIP() << "no /dev/gpiochip0 on this machine";
  auto by_name = GpiodChip::open("gpiochip0");
  auto by_path = GpiodChip::open("/dev/gpiochip0");

  ASSERT_TRUE(by_name.ok()) << by_name.error().to_string();
  ASSERT_TRUE(by_path.ok()) << by_path.error().to_string();
  EXPECT_EQ((*by_name)->name(), "gpiochip0");
  EXPECT_EQ((*by_path)->name(), "gpiochip0");
  EXPECT_EQ((*by_name)->line_count(), (*by_path)->line_count());
}

TEST(GpiodChipHardware, OpensAChipByItsLabel) {
  if (!chip0_present()) GTEST_SKIP() << "no /dev/gpiochip0 on this machine";
  auto chip0 = GpiodChip::open("/dev/gpiochip0");
  ASSERT_TRUE(chip0.ok()) << chip0.error().to_string();

  auto sut = GpiodChip::open((*chip0)->label());

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ((*sut)->label(), (*chip0)->label());
}

TEST(GpiodChipHardware, LineBeyondTheChipIsInvalidArgumentNamingIt) {
  if (!chip0_present()) GTEST_SKIP() << "no /dev/gpiochip0 on this machine";
  auto sut = GpiodChip::open("/dev/gpiochip0");
  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  hal::InputConfig config;
  config.offset = (*sut)->line_count();

  auto line = (*sut)->request_input(config);

  ASSERT_FALSE(line.ok());
  EXPECT_EQ(line.error().code(), Errc::kInvalidArgument);
  EXPECT_NE(line.error().message().find("gpiochip0"), std::string::npos) << line.error().message();
}

}  // namespace
}  // namespace mt::test
