#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>
#include <numbers>
#include <random>
#include <vector>

#include "mt/inference/mel.h"

// Counts every allocation made through operator new in this test binary, so that a test
// can prove the streaming hot path allocates nothing.
namespace {
std::atomic<long> g_allocations{0};
}  // namespace

// GCC 12 sees malloc/free inside replacement operators and warns about a mismatch that
// is not there (the pair is malloc/free on both sides).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t size) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace mt::inference {
namespace {

std::vector<float> speechlike(int n, unsigned seed) {
  // Noise plus a few tones with a slow envelope: energy in every band, changing over time.
  std::mt19937 rng(seed);
  std::normal_distribution<float> dist(0.0f, 0.05f);
  std::vector<float> x(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    const double t = i / 16000.0;
    const double env = 0.5 + 0.5 * std::sin(2.0 * std::numbers::pi * 3.0 * t);
    x[static_cast<size_t>(i)] =
        static_cast<float>(dist(rng) + env * (0.3 * std::sin(2.0 * std::numbers::pi * 180.0 * t) +
                                              0.1 * std::sin(2.0 * std::numbers::pi * 2300.0 * t)));
  }
  return x;
}

MelFrames offline(const std::vector<float>& x) {
  auto sut = MelSpectrogram::create();
  EXPECT_TRUE(sut.ok());
  auto frames = sut->compute(x);
  EXPECT_TRUE(frames.ok());
  return std::move(frames).value();
}

StreamingMel make_sut() {
  auto sut = StreamingMel::create();
  EXPECT_TRUE(sut.ok()) << sut.error().to_string();
  return std::move(sut).value();
}

// Pushes x in the given block sizes (cycling), checking frame indices arrive in order.
MelFrames stream(StreamingMel& sut, const std::vector<float>& x, const std::vector<size_t>& sizes) {
  MelFrames out;
  out.n_mels = 80;
  int64_t expected_t = sut.frames_emitted();
  size_t pos = 0;
  for (size_t i = 0; pos < x.size(); ++i) {
    const size_t n = std::min(sizes[i % sizes.size()], x.size() - pos);
    sut.push(std::span<const float>(x).subspan(pos, n), [&](int64_t t, std::span<const float> f) {
      EXPECT_EQ(t, expected_t++);
      EXPECT_EQ(f.size(), 80u);
      out.data.insert(out.data.end(), f.begin(), f.end());
    });
    pos += n;
  }
  return out;
}

float max_abs_diff(const MelFrames& a, const MelFrames& b) {
  EXPECT_EQ(a.data.size(), b.data.size());
  float worst = 0.0f;
  for (size_t i = 0; i < std::min(a.data.size(), b.data.size()); ++i) {
    worst = std::max(worst, std::abs(a.data[i] - b.data[i]));
  }
  return worst;
}

TEST(StreamingMel, FrameIsEmittedOnceItsLastSampleArrives) {
  StreamingMel sut = make_sut();
  const std::vector<float> x(1000, 0.25f);
  std::vector<int64_t> seen;
  auto record = [&](int64_t t, std::span<const float>) { seen.push_back(t); };

  EXPECT_EQ(sut.push(std::span<const float>(x).first(399), record), 0);
  EXPECT_EQ(sut.push(std::span<const float>(x).subspan(399, 1), record), 1);  // sample 399
  EXPECT_EQ(sut.push(std::span<const float>(x).subspan(400, 159), record), 0);
  EXPECT_EQ(sut.push(std::span<const float>(x).subspan(559, 1), record), 1);  // sample 559

  EXPECT_EQ(seen, (std::vector<int64_t>{0, 1}));
  EXPECT_EQ(sut.samples_pushed(), 560);
  EXPECT_EQ(sut.frames_emitted(), 2);
}

TEST(StreamingMel, EqualsOfflineForFixedBlockSizes) {
  const std::vector<float> x = speechlike(16000 * 2 + 123, 7);
  const MelFrames want = offline(x);
  for (size_t block : {size_t{1}, size_t{7}, size_t{160}, size_t{161}, size_t{4000}, x.size()}) {
    StreamingMel sut = make_sut();
    const MelFrames got = stream(sut, x, {block});
    ASSERT_EQ(got.n_frames(), want.n_frames()) << "block " << block;
    EXPECT_LT(max_abs_diff(got, want), 1e-5f) << "block " << block;
    // Both paths run the same code on the same 800 samples, so in fact bit for bit.
    EXPECT_EQ(max_abs_diff(got, want), 0.0f) << "block " << block;
  }
}

TEST(StreamingMel, EqualsOfflineForRandomPartitionsWithEmptyAndSingleSampleBlocks) {
  const std::vector<float> x = speechlike(16000 * 3 + 77, 8);
  const MelFrames want = offline(x);
  for (unsigned seed : {1u, 2u, 3u, 4u, 5u}) {
    std::mt19937 rng(seed);
    std::vector<size_t> sizes;
    const size_t menu[] = {0, 1, 7, 160, 4000};
    std::uniform_int_distribution<int> pick(0, 5);
    std::uniform_int_distribution<size_t> any(0, 600);
    for (int i = 0; i < 500; ++i) {
      const int c = pick(rng);
      sizes.push_back(c < 5 ? menu[c] : any(rng));
    }
    StreamingMel sut = make_sut();
    const MelFrames got = stream(sut, x, sizes);
    ASSERT_EQ(got.n_frames(), want.n_frames()) << "seed " << seed;
    EXPECT_LT(max_abs_diff(got, want), 1e-5f) << "seed " << seed;
  }
}

TEST(StreamingMel, EmptyBlockDoesNothing) {
  StreamingMel sut = make_sut();
  int calls = 0;
  EXPECT_EQ(sut.push({}, [&](int64_t, std::span<const float>) { ++calls; }), 0);
  EXPECT_EQ(calls, 0);
  EXPECT_EQ(sut.samples_pushed(), 0);
}

TEST(StreamingMel, MelFramesOverloadAppends) {
  const std::vector<float> x = speechlike(8000, 9);
  StreamingMel sut = make_sut();
  MelFrames got;

  const int a = sut.push(std::span<const float>(x).first(3000), got);
  const int b = sut.push(std::span<const float>(x).subspan(3000), got);

  EXPECT_EQ(got.n_mels, 80);
  EXPECT_EQ(a + b, got.n_frames());
  EXPECT_LT(max_abs_diff(got, offline(x)), 1e-5f);
}

TEST(StreamingMel, ResetStartsANewUtterance) {
  const std::vector<float> first = speechlike(5000, 10);
  const std::vector<float> second = speechlike(6000, 11);
  StreamingMel sut = make_sut();
  stream(sut, first, {333});

  sut.reset();

  EXPECT_EQ(sut.samples_pushed(), 0);
  EXPECT_EQ(sut.frames_emitted(), 0);
  const MelFrames got = stream(sut, second, {160});
  EXPECT_LT(max_abs_diff(got, offline(second)), 1e-5f);
}

TEST(AllocationCounter, SeesAllocations) {  // guards the zero-allocation test below
  const long before = g_allocations.load();
  auto v = std::make_unique<std::vector<float>>(100);
  EXPECT_GE(g_allocations.load() - before, 2);
}

TEST(StreamingMel, HistoryStaysBoundedAndHotPathAllocatesNothingOverLongStreams) {
  StreamingMel sut = make_sut();
  const std::vector<float> block = speechlike(160, 12);
  const size_t buffered = sut.buffered_samples();
  const size_t bytes = sut.memory_bytes();
  // One hour of 10 ms blocks (about 2 s); ten minutes under the sanitizers, which make
  // the loop about 15 times slower.
#if defined(__SANITIZE_ADDRESS__)
  constexpr int64_t kBlocks = 60000;
#else
  constexpr int64_t kBlocks = 360000;
#endif
  double checksum = 0.0;

  const long allocations_before = g_allocations.load();
  for (int64_t i = 0; i < kBlocks; ++i) {
    sut.push(block, [&](int64_t, std::span<const float> f) { checksum += f[40]; });
  }
  const long allocations = g_allocations.load() - allocations_before;

  EXPECT_EQ(allocations, 0);
  EXPECT_EQ(buffered, 800u);
  EXPECT_EQ(sut.buffered_samples(), buffered);
  EXPECT_EQ(sut.memory_bytes(), bytes);
  EXPECT_EQ(sut.samples_pushed(), kBlocks * 160);
  EXPECT_EQ(sut.frames_emitted(), (kBlocks * 160 - 400) / 160 + 1);
  EXPECT_TRUE(std::isfinite(checksum));
}

TEST(StreamingMel, RecoversAfterANonFiniteSample) {
  std::vector<float> x = speechlike(8000, 13);
  StreamingMel sut = make_sut();
  x[4000] = std::numeric_limits<float>::infinity();
  MelFrames got;

  sut.push(x, got);

  // Frames 23..27 cover sample 4000 (|4000 - 160 t| <= 400 within the window).
  x[4000] = 0.0f;
  const MelFrames clean = offline(x);
  ASSERT_EQ(got.n_frames(), clean.n_frames());
  for (int64_t t = 0; t < got.n_frames(); ++t) {
    const bool covers = t * 160 - 400 <= 4000 && 4000 < t * 160 + 400;
    for (size_t m = 0; m < 80; ++m) {
      if (!covers) {
        ASSERT_EQ(got.frame(t)[m], clean.frame(t)[m]) << "frame " << t;
      }
    }
  }
}

}  // namespace
}  // namespace mt::inference
