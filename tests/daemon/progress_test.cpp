// LosslessSource and ProgressBoard (firmware-host/daemon/include/mt/daemon/progress.h): a
// simulated source read only once the inference thread has caught up.
#include "mt/daemon/progress.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <future>

namespace mt::daemon {
namespace {

using namespace std::chrono_literals;

// A source whose reads return at once: a block of zeros, or the error it is told to give.
class InstantSource final : public hal::AudioSource {
 public:
  std::atomic<int> reads{0};
  Errc fail_with = Errc::kOk;

 private:
  Status do_open(const hal::AudioConfig&) override {
    set_state(hal::AudioState::kRunning);
    return Status::Ok();
  }
  Expected<hal::AudioBlock> do_read(std::span<float> out, int64_t) override {
    ++reads;
    if (fail_with != Errc::kOk) return Error(fail_with, "instant: told to fail");
    std::fill(out.begin(), out.end(), 0.0f);
    return hal::AudioBlock{out.size(), 0, 0};
  }
  void do_close() override { set_state(hal::AudioState::kClosed); }
  std::string do_describe() const override { return "instant"; }
};

struct Fixture {
  Fixture() {
    auto inner = std::make_unique<InstantSource>();
    source = inner.get();
    board->attach([this] { return backlog.load(); }, [this] { ++wakes; });
    lossless = std::make_unique<LosslessSource>(std::move(inner), board, clock);
    EXPECT_TRUE(lossless->open({}).ok());
  }
  std::future<bool> read_async() {
    return std::async(std::launch::async, [this] {
      std::vector<float> block(160);
      return lossless->read(block, kNsPerSec).ok();
    });
  }
  SimulatedClock clock{SimulatedClock::Mode::kFastForward};
  std::shared_ptr<ProgressBoard> board = std::make_shared<ProgressBoard>();
  std::atomic<uint64_t> backlog{0};
  std::atomic<int> wakes{0};
  InstantSource* source = nullptr;
  std::unique_ptr<LosslessSource> lossless;
};

TEST(LosslessSource, ReadsOnlyOnceTheModelHasTakenAllTheAudio) {
  Fixture f;
  f.backlog = 160;  // a chunk still in the ring
  auto r = f.read_async();
  EXPECT_EQ(r.wait_for(100ms), std::future_status::timeout);
  EXPECT_EQ(f.source->reads.load(), 0);
  f.backlog = 0;
  f.board->report({});
  ASSERT_EQ(r.wait_for(2s), std::future_status::ready);
  EXPECT_TRUE(r.get());
  EXPECT_EQ(f.source->reads.load(), 1);
}

TEST(LosslessSource, WaitsWhileTheSilenceBridgingAGoneMicrophoneLagsTheClock) {
  Fixture f;
  f.clock.sleep_until(f.clock.now_ns() + kNsPerSec);
  InferenceProgress p;
  p.bridging = true;
  p.timeline_ns = f.clock.now_ns() - 100 * kNsPerMs;  // 100 ms behind
  f.board->report(p);
  auto r = f.read_async();
  EXPECT_EQ(r.wait_for(100ms), std::future_status::timeout);
  p.timeline_ns = f.clock.now_ns() - 10 * kNsPerMs;  // within two chunks
  f.board->report(p);
  ASSERT_EQ(r.wait_for(2s), std::future_status::ready);
}

TEST(LosslessSource, AfterAFailedReadTheInferenceThreadIsWokenAndSeesThatMoment) {
  Fixture f;
  f.source->fail_with = Errc::kTimeout;
  std::vector<float> block(160);
  EXPECT_EQ(f.lossless->read(block, kNsPerSec).error().code(), Errc::kTimeout);
  f.source->fail_with = Errc::kOk;
  const int64_t failed_at = f.clock.now_ns();
  auto r = f.read_async();
  EXPECT_EQ(r.wait_for(100ms), std::future_status::timeout) << "the thread has not looked yet";
  EXPECT_GE(f.wakes.load(), 1);
  InferenceProgress p;
  p.seen_ns = failed_at;
  f.board->report(p);
  ASSERT_EQ(r.wait_for(2s), std::future_status::ready);
  EXPECT_EQ(f.source->reads.load(), 2);
}

TEST(LosslessSource, AStoppedBoardWaitsNoMore) {
  Fixture f;
  f.backlog = 160;
  auto r = f.read_async();
  EXPECT_EQ(r.wait_for(50ms), std::future_status::timeout);
  f.board->stop();
  ASSERT_EQ(r.wait_for(2s), std::future_status::ready);
}

// What the daemon's destructor does: the callbacks into it are dropped, and a source still
// waiting returns.
TEST(LosslessSource, ADetachedBoardCallsNothingAndWaitsNoMore) {
  Fixture f;
  f.backlog = 160;
  auto r = f.read_async();
  EXPECT_EQ(r.wait_for(50ms), std::future_status::timeout);
  const int wakes = f.wakes.load();
  f.board->detach();
  ASSERT_EQ(r.wait_for(2s), std::future_status::ready);
  f.board->wake_inference();
  EXPECT_EQ(f.wakes.load(), wakes);
  EXPECT_TRUE(f.board->last().stopped);
}

}  // namespace
}  // namespace mt::daemon
