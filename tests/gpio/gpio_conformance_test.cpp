// The hal::Gpio conformance suite (STYLE.md §6): the contract of mt/hal/gpio.h, run against every
// back end (gpio_harness.h). The sim chip runs on a fast-forward clock, so the timings below
// cost no real time there; on a gpio-sim chip through libgpiod they are real and generous.
#include <gtest/gtest.h>

#include <memory>
#include <string>

#include "gpio_harness.h"
#include "mt/hal/gpio.h"

namespace mt::test {
namespace {

using hal::GpioEvent;
using hal::InputConfig;
using hal::LineId;
using hal::OutputConfig;

constexpr int64_t kDebounceNs = 20 * kNsPerMs;
constexpr int64_t kGlitchNs = 1 * kNsPerMs;     // far shorter than the debounce
constexpr int64_t kEventTimeoutNs = kNsPerSec;  // long enough for any debounced edge
constexpr int64_t kQuietNs = 100 * kNsPerMs;    // "nothing happens" is checked this long

InputConfig input(unsigned offset, int64_t debounce_ns = kDebounceNs, bool active_low = false) {
  InputConfig config;
  config.offset = offset;
  config.debounce_ns = debounce_ns;
  config.active_low = active_low;
  config.label = "conformance-in";
  return config;
}

OutputConfig output(unsigned offset, bool initial_value = false, bool active_low = false) {
  OutputConfig config;
  config.offset = offset;
  config.initial_value = initial_value;
  config.active_low = active_low;
  config.label = "conformance-out";
  return config;
}

class GpioConformance : public ::testing::TestWithParam<GpioBackend> {
 protected:
  void SetUp() override {
    std::string skip_reason;
    harness_ = GetParam().make(&skip_reason);
    if (!harness_) GTEST_SKIP() << GetParam().name << ": " << skip_reason;
  }

  hal::Gpio& sut() { return harness_->gpio(); }
  GpioHarness& world() { return *harness_; }
  Clock& clock() { return harness_->clock(); }

  // Requests an input and fails the test if that does not work.
  LineId request(const InputConfig& config) {
    auto line = sut().request_input(config);
    EXPECT_TRUE(line.ok()) << line.error().to_string();
    return line.ok() ? *line : LineId{config.offset};
  }
  LineId request(const OutputConfig& config) {
    auto line = sut().request_output(config);
    EXPECT_TRUE(line.ok()) << line.error().to_string();
    return line.ok() ? *line : LineId{config.offset};
  }

 private:
  std::unique_ptr<GpioHarness> harness_;
};

// --- Inputs -------------------------------------------------------------------------------

TEST_P(GpioConformance, RequestInputReturnsTheLineAtItsOffset) {
  auto line = sut().request_input(input(2));

  ASSERT_TRUE(line.ok()) << line.error().to_string();
  EXPECT_EQ(line->offset, 2u);
}

TEST_P(GpioConformance, InputReadsTheLevelPresentAtTheRequest) {
  ASSERT_TRUE(world().drive(0, true).ok());
  const LineId line = request(input(0));

  auto value = sut().get(line);

  ASSERT_TRUE(value.ok()) << value.error().to_string();
  EXPECT_TRUE(*value);
}

TEST_P(GpioConformance, ActiveLowInputReadsTheInvertedLevel) {
  ASSERT_TRUE(world().drive(0, true).ok());
  const LineId line = request(input(0, kDebounceNs, /*active_low=*/true));

  auto value = sut().get(line);

  ASSERT_TRUE(value.ok()) << value.error().to_string();
  EXPECT_FALSE(*value);
}

TEST_P(GpioConformance, CleanEdgeIsReportedOnceStableForTheDebounceInterval) {
  const LineId line = request(input(0));
  const int64_t before = clock().now_ns();
  ASSERT_TRUE(world().drive(0, true).ok());
  const int64_t after = clock().now_ns();

  auto event = sut().wait_event(kEventTimeoutNs);

  ASSERT_TRUE(event.ok()) << event.error().to_string();
  ASSERT_TRUE(event->has_value());
  EXPECT_EQ((*event)->line, line);
  EXPECT_TRUE((*event)->value);
  EXPECT_GE((*event)->timestamp_ns, before);
  EXPECT_LE((*event)->timestamp_ns, after);
  EXPECT_GE(clock().now_ns(), (*event)->timestamp_ns + kDebounceNs);
}

TEST_P(GpioConformance, EdgeIsNotReportedBeforeTheDebounceIntervalHasPassed) {
  request(input(0));
  ASSERT_TRUE(world().drive(0, true).ok());

  auto event = sut().wait_event(kDebounceNs / 4);

  ASSERT_TRUE(event.ok()) << event.error().to_string();
  EXPECT_FALSE(event->has_value());
}

TEST_P(GpioConformance, BounceShorterThanTheDebounceIntervalProducesNoEvent) {
  const LineId line = request(input(0));
  ASSERT_TRUE(world().bounce(0, /*final_level=*/false, /*glitches=*/3, kGlitchNs).ok());

  auto event = sut().wait_event(kQuietNs);

  ASSERT_TRUE(event.ok()) << event.error().to_string();
  EXPECT_FALSE(event->has_value());
  auto value = sut().get(line);
  ASSERT_TRUE(value.ok());
  EXPECT_FALSE(*value);
}

TEST_P(GpioConformance, BounceSettlingAtANewLevelProducesOneEventTimedAtItsLastEdge) {
  request(input(0));
  const int64_t before = clock().now_ns();
  ASSERT_TRUE(world().bounce(0, /*final_level=*/true, /*glitches=*/3, kGlitchNs).ok());
  const int64_t after = clock().now_ns();

  auto first = sut().wait_event(kEventTimeoutNs);
  auto second = sut().wait_event(kQuietNs);

  ASSERT_TRUE(first.ok()) << first.error().to_string();
  ASSERT_TRUE(first->has_value());
  EXPECT_TRUE((*first)->value);
  EXPECT_GE((*first)->timestamp_ns, before + 6 * kGlitchNs);
  EXPECT_LE((*first)->timestamp_ns, after);
  ASSERT_TRUE(second.ok()) << second.error().to_string();
  EXPECT_FALSE(second->has_value());
}

TEST_P(GpioConformance, CleanEdgeAfterABounceIsReported) {
  request(input(0));
  ASSERT_TRUE(world().bounce(0, /*final_level=*/false, /*glitches=*/3, kGlitchNs).ok());
  clock().sleep_for(2 * kDebounceNs);
  ASSERT_TRUE(world().drive(0, true).ok());

  auto event = sut().wait_event(kEventTimeoutNs);

  ASSERT_TRUE(event.ok()) << event.error().to_string();
  ASSERT_TRUE(event->has_value());
  EXPECT_TRUE((*event)->value);
}

TEST_P(GpioConformance, ActiveLowInputReportsLogicalEdges) {
  ASSERT_TRUE(world().drive(0, true).ok());
  request(input(0, kDebounceNs, /*active_low=*/true));
  ASSERT_TRUE(world().drive(0, false).ok());

  auto event = sut().wait_event(kEventTimeoutNs);

  ASSERT_TRUE(event.ok()) << event.error().to_string();
  ASSERT_TRUE(event->has_value());
  EXPECT_TRUE((*event)->value);
}

TEST_P(GpioConformance, ZeroDebounceReportsEveryEdge) {
  request(input(0, /*debounce_ns=*/0));
  ASSERT_TRUE(world().bounce(0, /*final_level=*/true, /*glitches=*/1, kGlitchNs).ok());

  std::vector<bool> values;
  for (int i = 0; i < 3; ++i) {
    auto event = sut().wait_event(kEventTimeoutNs);
    ASSERT_TRUE(event.ok()) << event.error().to_string();
    ASSERT_TRUE(event->has_value()) << "event " << i;
    values.push_back((*event)->value);
  }

  EXPECT_EQ(values, (std::vector<bool>{true, false, true}));
}

TEST_P(GpioConformance, EventsOfSeveralLinesComeInOrderWithIncreasingTimestamps) {
  const LineId a = request(input(0));
  const LineId b = request(input(1));
  ASSERT_TRUE(world().drive(0, true).ok());
  clock().sleep_for(2 * kDebounceNs);
  ASSERT_TRUE(world().drive(1, true).ok());
  clock().sleep_for(2 * kDebounceNs);
  ASSERT_TRUE(world().drive(0, false).ok());

  std::vector<GpioEvent> events;
  for (int i = 0; i < 3; ++i) {
    auto event = sut().wait_event(kEventTimeoutNs);
    ASSERT_TRUE(event.ok()) << event.error().to_string();
    ASSERT_TRUE(event->has_value()) << "event " << i;
    events.push_back(**event);
  }

  EXPECT_EQ(events[0].line, a);
  EXPECT_TRUE(events[0].value);
  EXPECT_EQ(events[1].line, b);
  EXPECT_TRUE(events[1].value);
  EXPECT_EQ(events[2].line, a);
  EXPECT_FALSE(events[2].value);
  EXPECT_GE(events[1].timestamp_ns - events[0].timestamp_ns, 2 * kDebounceNs);
  EXPECT_GE(events[2].timestamp_ns - events[1].timestamp_ns, 2 * kDebounceNs);
}

TEST_P(GpioConformance, EventsComeInTheOrderTheyBecomeStable) {
  const LineId slow = request(input(0, /*debounce_ns=*/5 * kDebounceNs));
  const LineId fast = request(input(1, /*debounce_ns=*/kDebounceNs));
  ASSERT_TRUE(world().drive(0, true).ok());
  clock().sleep_for(kGlitchNs);
  ASSERT_TRUE(world().drive(1, true).ok());

  auto first = sut().wait_event(kEventTimeoutNs);
  auto second = sut().wait_event(kEventTimeoutNs);

  ASSERT_TRUE(first.ok() && first->has_value());
  ASSERT_TRUE(second.ok() && second->has_value());
  EXPECT_EQ((*first)->line, fast);
  EXPECT_EQ((*second)->line, slow);
}

TEST_P(GpioConformance, GetFollowsTheDebouncedLevelWithoutWaitEvent) {
  const LineId line = request(input(0));
  ASSERT_TRUE(world().drive(0, true).ok());
  clock().sleep_for(kDebounceNs + kGlitchNs);

  auto value = sut().get(line);

  ASSERT_TRUE(value.ok()) << value.error().to_string();
  EXPECT_TRUE(*value);
}

TEST_P(GpioConformance, GetKeepsTheOldLevelUntilTheDebounceIntervalHasPassed) {
  const LineId line = request(input(0));
  ASSERT_TRUE(world().drive(0, true).ok());

  auto value = sut().get(line);

  ASSERT_TRUE(value.ok()) << value.error().to_string();
  EXPECT_FALSE(*value);
}

TEST_P(GpioConformance, EdgeSeenByGetIsStillDeliveredAsAnEvent) {
  const LineId line = request(input(0));
  ASSERT_TRUE(world().drive(0, true).ok());
  clock().sleep_for(kDebounceNs + kGlitchNs);
  ASSERT_TRUE(sut().get(line).ok());

  auto event = sut().wait_event(0);

  ASSERT_TRUE(event.ok()) << event.error().to_string();
  ASSERT_TRUE(event->has_value());
  EXPECT_TRUE((*event)->value);
}

TEST_P(GpioConformance, WaitEventTimesOutWhenNothingHappens) {
  request(input(0));
  const int64_t start = clock().now_ns();

  auto event = sut().wait_event(kQuietNs);

  ASSERT_TRUE(event.ok()) << event.error().to_string();
  EXPECT_FALSE(event->has_value());
  EXPECT_GE(clock().now_ns() - start, kQuietNs);
}

TEST_P(GpioConformance, WaitEventWithoutInputLinesTimesOut) {
  const int64_t start = clock().now_ns();

  auto event = sut().wait_event(kQuietNs);

  ASSERT_TRUE(event.ok()) << event.error().to_string();
  EXPECT_FALSE(event->has_value());
  EXPECT_GE(clock().now_ns() - start, kQuietNs);
}

// --- Outputs ------------------------------------------------------------------------------

TEST_P(GpioConformance, OutputDrivesItsInitialValueAtTheRequest) {
  request(output(1, /*initial_value=*/true));

  auto level = world().output_level(1);

  ASSERT_TRUE(level.ok()) << level.error().to_string();
  EXPECT_TRUE(*level);
}

TEST_P(GpioConformance, ActiveLowOutputDrivesTheInvertedInitialValue) {
  request(output(1, /*initial_value=*/true, /*active_low=*/true));

  auto level = world().output_level(1);

  ASSERT_TRUE(level.ok()) << level.error().to_string();
  EXPECT_FALSE(*level);
}

TEST_P(GpioConformance, SetDrivesTheOutput) {
  const LineId line = request(output(1, /*initial_value=*/false));

  ASSERT_TRUE(sut().set(line, true).ok());

  auto level = world().output_level(1);
  ASSERT_TRUE(level.ok()) << level.error().to_string();
  EXPECT_TRUE(*level);
}

TEST_P(GpioConformance, ActiveLowSetDrivesTheInvertedLevel) {
  const LineId line = request(output(1, /*initial_value=*/false, /*active_low=*/true));

  ASSERT_TRUE(sut().set(line, true).ok());

  auto level = world().output_level(1);
  ASSERT_TRUE(level.ok()) << level.error().to_string();
  EXPECT_FALSE(*level);
}

TEST_P(GpioConformance, GetOnAnOutputReturnsTheLogicalValueLastSet) {
  const LineId line = request(output(1, /*initial_value=*/false, /*active_low=*/true));
  ASSERT_TRUE(sut().set(line, true).ok());

  auto value = sut().get(line);

  ASSERT_TRUE(value.ok()) << value.error().to_string();
  EXPECT_TRUE(*value);
}

// --- Errors -------------------------------------------------------------------------------

TEST_P(GpioConformance, InputOffsetOutOfRangeIsInvalidArgumentNamingOffsetChipAndLineCount) {
  const unsigned count = sut().line_count();

  auto line = sut().request_input(input(count));

  ASSERT_FALSE(line.ok());
  EXPECT_EQ(line.error().code(), Errc::kInvalidArgument);
  const std::string& message = line.error().message();
  EXPECT_NE(message.find("offset " + std::to_string(count)), std::string::npos) << message;
  EXPECT_NE(message.find(sut().name()), std::string::npos) << message;
  EXPECT_NE(message.find("has " + std::to_string(count) + " lines"), std::string::npos) << message;
}

TEST_P(GpioConformance, OutputOffsetOutOfRangeIsInvalidArgument) {
  auto line = sut().request_output(output(sut().line_count() + 7));

  ASSERT_FALSE(line.ok());
  EXPECT_EQ(line.error().code(), Errc::kInvalidArgument);
}

TEST_P(GpioConformance, SecondRequestOfALineIsBusy) {
  request(input(0));

  auto again = sut().request_output(output(0));

  ASSERT_FALSE(again.ok());
  EXPECT_EQ(again.error().code(), Errc::kBusy);
}

TEST_P(GpioConformance, SetOnAnInputIsInvalidArgument) {
  const LineId line = request(input(0));

  Status status = sut().set(line, true);

  ASSERT_FALSE(status.ok());
  EXPECT_EQ(status.code(), Errc::kInvalidArgument);
}

TEST_P(GpioConformance, GetOnAnUnrequestedLineIsInvalidArgument) {
  auto value = sut().get(LineId{3});

  ASSERT_FALSE(value.ok());
  EXPECT_EQ(value.error().code(), Errc::kInvalidArgument);
}

TEST_P(GpioConformance, DebounceOutOfRangeIsInvalidArgument) {
  auto negative = sut().request_input(input(0, /*debounce_ns=*/-1));
  auto too_long = sut().request_input(input(0, hal::Gpio::kMaxDebounceNs + 1));

  ASSERT_FALSE(negative.ok());
  EXPECT_EQ(negative.error().code(), Errc::kInvalidArgument);
  ASSERT_FALSE(too_long.ok());
  EXPECT_EQ(too_long.error().code(), Errc::kInvalidArgument);
}

TEST_P(GpioConformance, OverlongLabelIsInvalidArgument) {
  InputConfig config = input(0);
  config.label = std::string(hal::Gpio::kMaxLabelLength + 1, 'x');

  auto line = sut().request_input(config);

  ASSERT_FALSE(line.ok());
  EXPECT_EQ(line.error().code(), Errc::kInvalidArgument);
}

TEST_P(GpioConformance, NegativeTimeoutIsInvalidArgument) {
  auto event = sut().wait_event(-1);

  ASSERT_FALSE(event.ok());
  EXPECT_EQ(event.error().code(), Errc::kInvalidArgument);
}

TEST_P(GpioConformance, ReleasedLineCanBeRequestedAgain) {
  const LineId line = request(input(0));
  ASSERT_TRUE(sut().release(line).ok());

  auto again = sut().request_output(output(0));

  EXPECT_TRUE(again.ok()) << again.error().to_string();
}

TEST_P(GpioConformance, ReleasedLineIsNoLongerUsable) {
  const LineId line = request(output(1));
  ASSERT_TRUE(sut().release(line).ok());

  Status status = sut().set(line, true);

  ASSERT_FALSE(status.ok());
  EXPECT_EQ(status.code(), Errc::kInvalidArgument);
}

TEST_P(GpioConformance, EveryCallAfterCloseIsClosed) {
  const LineId line = request(output(1));
  sut().close();

  EXPECT_EQ(sut().set(line, true).code(), Errc::kClosed);
  auto value = sut().get(line);
  ASSERT_FALSE(value.ok());
  EXPECT_EQ(value.error().code(), Errc::kClosed);
  auto requested = sut().request_input(input(0));
  ASSERT_FALSE(requested.ok());
  EXPECT_EQ(requested.error().code(), Errc::kClosed);
  auto event = sut().wait_event(0);
  ASSERT_FALSE(event.ok());
  EXPECT_EQ(event.error().code(), Errc::kClosed);
}

INSTANTIATE_TEST_SUITE_P(Backends, GpioConformance, ::testing::ValuesIn(gpio_backends()),
                         [](const ::testing::TestParamInfo<GpioBackend>& param_info) {
                           return param_info.param.name;
                         });

}  // namespace
}  // namespace mt::test
