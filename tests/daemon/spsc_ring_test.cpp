// mt::daemon::SpscRing: the lock-free ring between meshtalkd's capture and inference threads.
#include "mt/daemon/spsc_ring.h"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

namespace mt::daemon {
namespace {

TEST(SpscRing, CapacityIsRoundedUpToAPowerOfTwo) {
  EXPECT_EQ(SpscRing<int>(0).capacity(), 2u);
  EXPECT_EQ(SpscRing<int>(3).capacity(), 4u);
  EXPECT_EQ(SpscRing<int>(256).capacity(), 256u);
  EXPECT_EQ(SpscRing<int>(257).capacity(), 512u);
}

TEST(SpscRing, HandsItemsOutInTheOrderTheyWentIn) {
  SpscRing<int> sut(4);
  ASSERT_TRUE(sut.try_push(1));
  ASSERT_TRUE(sut.try_push(2));
  int out = 0;
  ASSERT_TRUE(sut.try_pop(&out));
  EXPECT_EQ(out, 1);
  ASSERT_TRUE(sut.try_pop(&out));
  EXPECT_EQ(out, 2);
  EXPECT_FALSE(sut.try_pop(&out));
}

TEST(SpscRing, EveryCapacitySlotIsUsableAndAFullRingRefusesWithoutChange) {
  SpscRing<int> sut(4);
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(sut.try_push(i));
  EXPECT_EQ(sut.size(), 4u);
  EXPECT_FALSE(sut.try_push(99));
  EXPECT_EQ(sut.producer_slot(), nullptr);
  int out = -1;
  ASSERT_TRUE(sut.try_pop(&out));
  EXPECT_EQ(out, 0);
  EXPECT_TRUE(sut.try_push(4));
  for (int want = 1; want <= 4; ++want) {
    ASSERT_TRUE(sut.try_pop(&out));
    EXPECT_EQ(out, want);
  }
}

TEST(SpscRing, AnEmptyRingHasNoFront) {
  SpscRing<int> sut(8);
  EXPECT_TRUE(sut.empty());
  EXPECT_EQ(sut.front(), nullptr);
}

TEST(SpscRing, ItemsCanBeFilledInPlaceAndReadInPlace) {
  struct Chunk {
    int64_t t = 0;
    int data[16] = {};
  };
  SpscRing<Chunk> sut(2);
  Chunk* slot = sut.producer_slot();
  ASSERT_NE(slot, nullptr);
  slot->t = 42;
  slot->data[15] = 7;
  sut.commit();
  Chunk* front = sut.front();
  ASSERT_NE(front, nullptr);
  EXPECT_EQ(front->t, 42);
  EXPECT_EQ(front->data[15], 7);
  sut.pop();
  EXPECT_TRUE(sut.empty());
}

TEST(SpscRing, WrapsAroundManyTimes) {
  SpscRing<uint64_t> sut(4);
  uint64_t next_out = 0;
  for (uint64_t i = 0; i < 1000; ++i) {
    ASSERT_TRUE(sut.try_push(i));
    if (i % 3 == 2) {
      uint64_t v = 0;
      while (sut.try_pop(&v)) EXPECT_EQ(v, next_out++);
    }
  }
}

// Two threads, a million items through a small ring: every item arrives once, in order, whole.
TEST(SpscRing, TwoThreadsPassEveryItemOnceInOrderAndWhole) {
  struct Item {
    uint64_t seq = 0;
    uint64_t check = 0;  // a function of seq: a torn item would not match
  };
  constexpr uint64_t kItems = 1'000'000;
  SpscRing<Item> sut(64);
  std::atomic<bool> failed{false};
  std::thread producer([&] {
    for (uint64_t i = 0; i < kItems;) {
      if (sut.try_push({i, i * 0x9E3779B97F4A7C15ull})) {
        ++i;
      } else {
        std::this_thread::yield();
      }
    }
  });
  uint64_t expected = 0;
  while (expected < kItems) {
    Item it;
    if (!sut.try_pop(&it)) {
      std::this_thread::yield();
      continue;
    }
    if (it.seq != expected || it.check != it.seq * 0x9E3779B97F4A7C15ull) failed = true;
    ++expected;
  }
  producer.join();
  EXPECT_FALSE(failed.load());
  EXPECT_TRUE(sut.empty());
}

}  // namespace
}  // namespace mt::daemon
