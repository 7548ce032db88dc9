#include <gtest/gtest.h>

#include <thread>

#include "mt/core/clock.h"
#include "mt/core/error.h"
#include "mt/core/json.h"
#include "mt/core/posix.h"
#include "mt/core/sha256.h"
#include "mt/core/stats.h"

namespace mt {
namespace {

Expected<int> parse_positive(int v) {
  if (v <= 0) return Error(Errc::kInvalidArgument, "value " + std::to_string(v) + " is not positive");
  return v;
}

Status chain(int v) {
  MT_RETURN_IF_ERROR(parse_positive(v).ok() ? Status::Ok() : Status(parse_positive(v).error()));
  return Status::Ok();
}

TEST(Expected, HoldsValueOrError) {
  auto ok = parse_positive(3);
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(*ok, 3);
  auto bad = parse_positive(-2);
  ASSERT_FALSE(bad.ok());
  EXPECT_EQ(bad.error().code(), Errc::kInvalidArgument);
  EXPECT_EQ(bad.error().to_string(), "value -2 is not positive [invalid_argument]");
}

TEST(Status, ReturnIfErrorPropagates) {
  EXPECT_TRUE(chain(1).ok());
  EXPECT_EQ(chain(0).code(), Errc::kInvalidArgument);
}

TEST(ErrnoError, NamesCallArgumentsAndMapsCode) {
  Error e = errno_error("open", "/nonexistent", ENOENT);
  EXPECT_EQ(e.code(), Errc::kNotFound);
  EXPECT_NE(e.message().find("open(/nonexistent) failed"), std::string::npos);
  EXPECT_EQ(errc_from_errno(-ENODEV), Errc::kDeviceGone);
  EXPECT_EQ(errc_from_errno(EPIPE), Errc::kOverrun);
  EXPECT_TRUE(check_neg_errno(0, "x", "").ok());
  EXPECT_EQ(check_neg_errno(-EBUSY, "x", "").code(), Errc::kBusy);
}

TEST(CheckRegularFile, NamesTheRealCauseOfAPathThatIsNoFile) {
  EXPECT_TRUE(check_regular_file("/proc/self/status", "status file").ok());
  const Status missing = check_regular_file("/nonexistent/x.wav", "audio file");
  EXPECT_EQ(missing.code(), Errc::kNotFound);
  EXPECT_EQ(missing.error().message(), "audio file /nonexistent/x.wav does not exist");
  EXPECT_EQ(check_regular_file("/proc/self/status/x", "audio file").code(), Errc::kNotFound);
  const Status dir = check_regular_file("/tmp", "model file");
  EXPECT_EQ(dir.code(), Errc::kInvalidArgument);
  EXPECT_EQ(dir.error().message(), "model file /tmp is a directory");
  EXPECT_EQ(check_regular_file("/dev/null", "model file").error().message(),
            "model file /dev/null is not a regular file (a FIFO, socket or device)");
}

TEST(SimulatedClock, FastForwardSleepJumpsTime) {
  SimulatedClock sut(SimulatedClock::Mode::kFastForward, 0);
  sut.sleep_until(60 * kNsPerSec);
  EXPECT_EQ(sut.now_ns(), 60 * kNsPerSec);
  sut.sleep_until(10);  // never backwards
  EXPECT_EQ(sut.now_ns(), 60 * kNsPerSec);
}

TEST(SimulatedClock, ManualSleepWaitsForAdvance) {
  SimulatedClock sut(SimulatedClock::Mode::kManual, 0);
  std::atomic<bool> woke{false};
  std::thread sleeper([&] {
    sut.sleep_until(5 * kNsPerMs);
    woke = true;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  EXPECT_FALSE(woke.load());
  sut.advance(5 * kNsPerMs);
  sleeper.join();
  EXPECT_TRUE(woke.load());
}

TEST(MonotonicClock, IsMonotonicAndSleeps) {
  auto& sut = MonotonicClock::instance();
  const int64_t t0 = sut.now_ns();
  sut.sleep_for(2 * kNsPerMs);
  EXPECT_GE(sut.now_ns() - t0, 2 * kNsPerMs);
}

TEST(Json, WritesObjectInOrderWithEscapes) {
  JsonObject sut;
  sut.add("frames", uint64_t{3}).add("fps", 29.5).add("name", "a\"b").add("ok", true);
  EXPECT_EQ(sut.str(), R"({"frames":3,"fps":29.5,"name":"a\"b","ok":true})");
}

TEST(Json, NonFiniteBecomesNull) {
  JsonObject sut;
  sut.add("x", 1.0 / 0.0);
  EXPECT_EQ(sut.str(), R"({"x":null})");
}

TEST(Quantile, InterpolatesLikeNumpy) {
  EXPECT_DOUBLE_EQ(quantile({1, 2, 3, 4}, 0.5), 2.5);
  EXPECT_DOUBLE_EQ(quantile({5, 1, 3}, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(quantile({5, 1, 3}, 1.0), 5.0);
  EXPECT_DOUBLE_EQ(quantile({}, 0.5), 0.0);
  EXPECT_NEAR(quantile({1, 2, 3, 4, 5, 6, 7, 8, 9, 10}, 0.99), 9.91, 1e-12);
}

TEST(SlidingWindow, KeepsOnlyTheLastSamples) {
  SlidingWindow sut(3);
  for (double v : {100.0, 1.0, 2.0, 3.0}) sut.push(v);
  EXPECT_EQ(sut.size(), 3u);
  EXPECT_DOUBLE_EQ(sut.quantile(1.0), 3.0);
}

}  // namespace
}  // namespace mt

// ---- SHA-256 (FIPS 180-4 examples) -----------------------------------------------------------

namespace mt {
namespace {

std::string sha_of(const std::string& s) {
  return sha256_hex({reinterpret_cast<const uint8_t*>(s.data()), s.size()});
}

TEST(Sha256, MatchesTheStandardsExamples) {
  EXPECT_EQ(sha_of(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha_of("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha_of("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

TEST(Sha256, PiecewiseUpdatesGiveTheWholeMessagesDigest) {
  const std::string msg(1000, 'a');
  Sha256 sut;
  for (size_t i = 0; i < msg.size(); i += 7) {
    const size_t n = std::min<size_t>(7, msg.size() - i);
    sut.update({reinterpret_cast<const uint8_t*>(msg.data() + i), n});
  }
  EXPECT_EQ(sut.finish_hex(), sha_of(msg));
  EXPECT_EQ(sha_of(std::string(1000000, 'a')),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
}

}  // namespace
}  // namespace mt
