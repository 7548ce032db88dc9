// sim::SimGpioChip beyond the hal::Gpio contract (which gpio_conformance_test.cpp checks):
// creation, the test backdoor, and how waits pass time on each kind of clock.
#include "mt/sim/sim_gpio.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <memory>
#include <optional>
#include <thread>

#include "mt/sim/sim_gpio_backdoor.h"

namespace mt::sim {
namespace {

using hal::GpioEvent;
using hal::InputConfig;
using hal::LineId;
using hal::OutputConfig;

std::unique_ptr<SimGpioChip> make_chip(Clock& clock, SimGpioChip::IdleWait idle_wait) {
  SimGpioChip::Options options;
  options.name = "gpio-sim-unit";
  options.num_lines = 4;
  options.clock = &clock;
  options.idle_wait = idle_wait;
  auto chip = SimGpioChip::create(options);
  EXPECT_TRUE(chip.ok()) << chip.error().to_string();
  return chip.ok() ? std::move(*chip) : nullptr;
}

InputConfig input(unsigned offset, int64_t debounce_ns, const std::string& label = "test-in") {
  InputConfig config;
  config.offset = offset;
  config.debounce_ns = debounce_ns;
  config.label = label;
  return config;
}

OutputConfig output(unsigned offset, bool initial_value = false) {
  OutputConfig config;
  config.offset = offset;
  config.initial_value = initial_value;
  config.label = "test-led";
  return config;
}

double real_seconds_since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// A fast-forward clock and a chip that sleeps on it: the single-threaded test setting.
class SimGpioFastForward : public ::testing::Test {
 protected:
  SimulatedClock clock_{SimulatedClock::Mode::kFastForward};
  std::unique_ptr<SimGpioChip> sut_ = make_chip(clock_, SimGpioChip::IdleWait::kSleepOnClock);
  SimGpioBackdoor backdoor_{*sut_};
};

// --- Creation -----------------------------------------------------------------------------

TEST(SimGpioChipCreate, ZeroLinesIsInvalidArgument) {
  SimGpioChip::Options options;
  options.num_lines = 0;

  auto sut = SimGpioChip::create(options);

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kInvalidArgument);
}

TEST(SimGpioChipCreate, MoreThanTheMaximumLinesIsInvalidArgument) {
  SimGpioChip::Options options;
  options.num_lines = SimGpioChip::kMaxLines + 1;

  auto sut = SimGpioChip::create(options);

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kInvalidArgument);
}

TEST(SimGpioChipCreate, EmptyNameIsInvalidArgument) {
  SimGpioChip::Options options;
  options.name = "";

  auto sut = SimGpioChip::create(options);

  ASSERT_FALSE(sut.ok());
  EXPECT_EQ(sut.error().code(), Errc::kInvalidArgument);
}

TEST(SimGpioChipCreate, ChipHasTheGivenNameAndLineCount) {
  SimGpioChip::Options options;
  options.name = "left-temple";
  options.num_lines = 5;

  auto sut = SimGpioChip::create(options);

  ASSERT_TRUE(sut.ok()) << sut.error().to_string();
  EXPECT_EQ((*sut)->name(), "left-temple");
  EXPECT_EQ((*sut)->line_count(), 5u);
}

// --- Backdoor -----------------------------------------------------------------------------

TEST_F(SimGpioFastForward, BackdoorSeesWhoHoldsALine) {
  ASSERT_TRUE(sut_->request_input(input(2, 0, "mute-switch")).ok());

  auto line = backdoor_.line(2);

  ASSERT_TRUE(line.ok()) << line.error().to_string();
  EXPECT_EQ(line->use, SimGpioBackdoor::Use::kInput);
  EXPECT_EQ(line->label, "mute-switch");
}

TEST_F(SimGpioFastForward, ReleasedLineIsFreeAgain) {
  auto requested = sut_->request_output(output(1));
  ASSERT_TRUE(requested.ok());
  ASSERT_TRUE(sut_->release(*requested).ok());

  auto line = backdoor_.line(1);

  ASSERT_TRUE(line.ok());
  EXPECT_EQ(line->use, SimGpioBackdoor::Use::kFree);
  EXPECT_EQ(line->label, "");
}

TEST_F(SimGpioFastForward, CloseFreesEveryLine) {
  ASSERT_TRUE(sut_->request_input(input(0, 0)).ok());
  ASSERT_TRUE(sut_->request_output(output(1)).ok());

  sut_->close();

  EXPECT_EQ(backdoor_.line(0)->use, SimGpioBackdoor::Use::kFree);
  EXPECT_EQ(backdoor_.line(1)->use, SimGpioBackdoor::Use::kFree);
}

TEST_F(SimGpioFastForward, WriteCountCountsEverySetButNotTheInitialValue) {
  auto led = sut_->request_output(output(1, /*initial_value=*/true));
  ASSERT_TRUE(led.ok());
  ASSERT_TRUE(sut_->set(*led, true).ok());
  ASSERT_TRUE(sut_->set(*led, true).ok());

  auto line = backdoor_.line(1);

  ASSERT_TRUE(line.ok());
  EXPECT_EQ(line->writes, 2u);
}

TEST_F(SimGpioFastForward, DrivingAnOutputFromOutsideIsInvalidArgument) {
  ASSERT_TRUE(sut_->request_output(output(1)).ok());

  Status status = backdoor_.set_input(1, true);

  ASSERT_FALSE(status.ok());
  EXPECT_EQ(status.code(), Errc::kInvalidArgument);
}

TEST_F(SimGpioFastForward, BackdoorOffsetOutOfRangeIsInvalidArgument) {
  Status status = backdoor_.set_input(4, true);
  auto line = backdoor_.line(4);

  EXPECT_EQ(status.code(), Errc::kInvalidArgument);
  ASSERT_FALSE(line.ok());
  EXPECT_EQ(line.error().code(), Errc::kInvalidArgument);
}

TEST_F(SimGpioFastForward, LevelAppliedToAFreeLineIsReadByALaterRequest) {
  ASSERT_TRUE(backdoor_.set_input(3, true).ok());

  auto line = sut_->request_input(input(3, 0));

  ASSERT_TRUE(line.ok());
  auto value = sut_->get(*line);
  ASSERT_TRUE(value.ok());
  EXPECT_TRUE(*value);
}

TEST_F(SimGpioFastForward, InjectBounceTakesTwoIntervalsPerGlitchOnTheClock) {
  const int64_t start = clock_.now_ns();

  ASSERT_TRUE(backdoor_.inject_bounce(0, true, /*glitches=*/4, 3 * kNsPerMs).ok());

  EXPECT_EQ(clock_.now_ns() - start, 2 * 4 * 3 * kNsPerMs);
}

TEST_F(SimGpioFastForward, InjectBounceEndsAtTheFinalLevel) {
  ASSERT_TRUE(backdoor_.inject_bounce(0, true, /*glitches=*/3, kNsPerMs).ok());

  auto line = backdoor_.line(0);

  ASSERT_TRUE(line.ok());
  EXPECT_TRUE(line->raw_level);
}

TEST_F(SimGpioFastForward, InjectBounceGivesTheRawEdgesToADebounceOfZero) {
  ASSERT_TRUE(sut_->request_input(input(0, /*debounce_ns=*/0)).ok());
  ASSERT_TRUE(backdoor_.inject_bounce(0, true, /*glitches=*/2, kNsPerMs).ok());

  int events = 0;
  for (;;) {
    auto event = sut_->wait_event(0);
    ASSERT_TRUE(event.ok());
    if (!event->has_value()) break;
    ++events;
  }

  EXPECT_EQ(events, 5);  // up, then down-up twice
}

TEST_F(SimGpioFastForward, InjectBounceRejectsNegativeArguments) {
  EXPECT_EQ(backdoor_.inject_bounce(0, true, -1, kNsPerMs).code(), Errc::kInvalidArgument);
  EXPECT_EQ(backdoor_.inject_bounce(0, true, 1, -kNsPerMs).code(), Errc::kInvalidArgument);
}

// --- Event queue (front door, observable only with many edges) -----------------------------

TEST_F(SimGpioFastForward, EventQueueKeepsTheNewestEventsWhenNobodyWaits) {
  auto line = sut_->request_input(input(0, /*debounce_ns=*/0));
  ASSERT_TRUE(line.ok());
  const std::size_t edges = hal::Gpio::kMaxQueuedEvents + 10;
  for (std::size_t i = 0; i < edges; ++i) {
    ASSERT_TRUE(backdoor_.set_input(0, i % 2 == 0).ok());
    clock_.advance(kNsPerMs);
    ASSERT_TRUE(sut_->get(*line).ok());  // takes the edge in, as an idle policy thread would
  }

  std::size_t delivered = 0;
  std::optional<GpioEvent> first;
  for (;;) {
    auto event = sut_->wait_event(0);
    ASSERT_TRUE(event.ok());
    if (!event->has_value()) break;
    if (!first) first = **event;
    ++delivered;
  }

  EXPECT_EQ(delivered, hal::Gpio::kMaxQueuedEvents);
  ASSERT_TRUE(first.has_value());
  EXPECT_EQ(first->value, 10 % 2 == 0);  // edges 0..9 were dropped; edge 10 drove it high
}

// --- Time and threads ---------------------------------------------------------------------

TEST(SimGpioClock, FastForwardWaitReturnsAtOnceWithTheClockAtTheDeadline) {
  SimulatedClock clock(SimulatedClock::Mode::kFastForward);
  auto sut = make_chip(clock, SimGpioChip::IdleWait::kSleepOnClock);
  ASSERT_TRUE(sut->request_input(input(0, 10 * kNsPerMs)).ok());
  const int64_t start = clock.now_ns();
  const auto real_start = std::chrono::steady_clock::now();

  auto event = sut->wait_event(10 * kNsPerSec);

  ASSERT_TRUE(event.ok());
  EXPECT_FALSE(event->has_value());
  EXPECT_EQ(clock.now_ns() - start, 10 * kNsPerSec);
  EXPECT_LT(real_seconds_since(real_start), 1.0);
}

TEST(SimGpioClock, FastForwardWaitStopsAtTheDebounceDeadline) {
  SimulatedClock clock(SimulatedClock::Mode::kFastForward);
  auto sut = make_chip(clock, SimGpioChip::IdleWait::kSleepOnClock);
  SimGpioBackdoor backdoor(*sut);
  ASSERT_TRUE(sut->request_input(input(0, 10 * kNsPerMs)).ok());
  const int64_t edge_at = clock.now_ns();
  ASSERT_TRUE(backdoor.set_input(0, true).ok());

  auto event = sut->wait_event(10 * kNsPerSec);

  ASSERT_TRUE(event.ok());
  ASSERT_TRUE(event->has_value());
  EXPECT_EQ((*event)->timestamp_ns, edge_at);
  EXPECT_EQ(clock.now_ns(), edge_at + 10 * kNsPerMs);
}

TEST(SimGpioThreads, WaitWakesPromptlyWhenAnotherThreadInjectsAnEdge) {
  auto sut = make_chip(MonotonicClock::instance(), SimGpioChip::IdleWait::kBlock);
  SimGpioBackdoor backdoor(*sut);
  ASSERT_TRUE(sut->request_input(input(0, /*debounce_ns=*/0)).ok());
  std::thread world([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    EXPECT_TRUE(backdoor.set_input(0, true).ok());
  });
  const auto real_start = std::chrono::steady_clock::now();

  auto event = sut->wait_event(30 * kNsPerSec);

  const double waited = real_seconds_since(real_start);
  world.join();
  ASSERT_TRUE(event.ok()) << event.error().to_string();
  ASSERT_TRUE(event->has_value());
  EXPECT_TRUE((*event)->value);
  EXPECT_LT(waited, 5.0);  // woken by the edge, not by the 30 s timeout
}

TEST(SimGpioThreads, ManualClockWaitEndsWhenTheTestAdvancesTheClockPastItsDeadline) {
  SimulatedClock clock(SimulatedClock::Mode::kManual);
  auto sut = make_chip(clock, SimGpioChip::IdleWait::kBlock);
  ASSERT_TRUE(sut->request_input(input(0, 0)).ok());
  std::atomic<bool> done{false};
  Expected<std::optional<GpioEvent>> result = Error(Errc::kInternal, "wait did not run");
  std::thread waiter([&] {
    result = sut->wait_event(100 * kNsPerMs);
    done = true;
  });

  // The waiter's deadline is 100 ms after whatever the clock read when it started, so keep
  // advancing until it is over.
  const auto real_start = std::chrono::steady_clock::now();
  while (!done && real_seconds_since(real_start) < 10.0) {
    clock.advance(10 * kNsPerMs);
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  waiter.join();

  ASSERT_TRUE(result.ok()) << result.error().to_string();
  EXPECT_FALSE(result->has_value());
}

TEST(SimGpioThreads, ManualClockDebounceMaturesWhenTheTestAdvancesTheClock) {
  SimulatedClock clock(SimulatedClock::Mode::kManual);
  auto sut = make_chip(clock, SimGpioChip::IdleWait::kBlock);
  SimGpioBackdoor backdoor(*sut);
  ASSERT_TRUE(sut->request_input(input(0, 10 * kNsPerMs)).ok());
  const int64_t edge_at = clock.now_ns();
  ASSERT_TRUE(backdoor.set_input(0, true).ok());
  std::atomic<bool> done{false};
  Expected<std::optional<GpioEvent>> result = Error(Errc::kInternal, "wait did not run");
  std::thread waiter([&] {
    result = sut->wait_event(kNsPerSec);
    done = true;
  });

  const auto real_start = std::chrono::steady_clock::now();
  while (!done && real_seconds_since(real_start) < 10.0) {
    if (clock.now_ns() < edge_at + 10 * kNsPerMs) clock.advance(kNsPerMs);
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  waiter.join();

  ASSERT_TRUE(result.ok()) << result.error().to_string();
  ASSERT_TRUE(result->has_value());
  EXPECT_EQ((*result)->timestamp_ns, edge_at);
  EXPECT_EQ(clock.now_ns(), edge_at + 10 * kNsPerMs);
}

TEST(SimGpioThreads, SetFromAnotherThreadWhileAWaitIsInProgress) {
  auto sut = make_chip(MonotonicClock::instance(), SimGpioChip::IdleWait::kBlock);
  SimGpioBackdoor backdoor(*sut);
  ASSERT_TRUE(sut->request_input(input(0, 0)).ok());
  auto led = sut->request_output(output(1));
  ASSERT_TRUE(led.ok());
  std::thread waiter([&] { EXPECT_TRUE(sut->wait_event(200 * kNsPerMs).ok()); });

  for (int i = 0; i < 20; ++i) ASSERT_TRUE(sut->set(*led, i % 2 == 0).ok());
  waiter.join();

  EXPECT_EQ(backdoor.line(1)->writes, 20u);
  EXPECT_FALSE(backdoor.line(1)->raw_level);
}

}  // namespace
}  // namespace mt::sim
