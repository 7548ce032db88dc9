// A bounded, lock-free, single-producer single-consumer ring: how captured audio travels from
// meshtalkd's capture thread to its inference thread without either ever waiting for the other.
//
// Contract.
//   Threads: exactly one producer thread calls try_push() / producer_slot() + commit(), and
//     exactly one consumer thread calls front() / pop() / try_pop(); size() and capacity() may
//     be called from any thread (size() is then a snapshot that may be stale by the time it
//     returns). Neither side ever blocks, allocates or makes a system call.
//   Capacity: a power of two given at construction (2 .. 2^30); all slots are usable.
//   Full: try_push() on a full ring returns false and changes nothing: the producer decides
//     what to do with the item (meshtalkd counts it as dropped audio). Empty: front() is null.
//   Memory order: an item is fully written before the consumer can see it (release on the
//     producer's index, acquire on the consumer's read of it), and a slot is fully read before
//     the producer can reuse it (release on the consumer's index).
// T must be default-constructible and copy- or move-assignable; slots are constructed once, up
// front, so that pushing does not allocate.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>
#include <utility>

namespace mt::daemon {

template <typename T>
class SpscRing {
 public:
  // `capacity` is rounded up to a power of two (at least 2).
  explicit SpscRing(std::size_t capacity)
      : capacity_(round_up(capacity)), mask_(capacity_ - 1), slots_(new T[capacity_]) {}
  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;

  std::size_t capacity() const { return capacity_; }
  // Items in the ring now (any thread; a snapshot).
  std::size_t size() const {
    const uint64_t tail = tail_.load(std::memory_order_acquire);
    const uint64_t head = head_.load(std::memory_order_acquire);
    return static_cast<std::size_t>(tail - head);
  }
  bool empty() const { return size() == 0; }

  // ---- producer ------------------------------------------------------------------------
  // The slot the next commit() publishes, or null when the ring is full. Lets the producer
  // fill an item in place instead of copying it.
  T* producer_slot() {
    const uint64_t tail = tail_.load(std::memory_order_relaxed);
    if (tail - head_cache_ == capacity_) {
      head_cache_ = head_.load(std::memory_order_acquire);
      if (tail - head_cache_ == capacity_) return nullptr;
    }
    return &slots_[tail & mask_];
  }
  // Publishes the slot producer_slot() returned (which must not have been null).
  void commit() {
    tail_.store(tail_.load(std::memory_order_relaxed) + 1, std::memory_order_release);
  }
  bool try_push(T item) {
    T* slot = producer_slot();
    if (slot == nullptr) return false;
    *slot = std::move(item);
    commit();
    return true;
  }

  // ---- consumer ------------------------------------------------------------------------
  // The oldest item, or null when the ring is empty. Valid until pop().
  T* front() {
    const uint64_t head = head_.load(std::memory_order_relaxed);
    if (head == tail_cache_) {
      tail_cache_ = tail_.load(std::memory_order_acquire);
      if (head == tail_cache_) return nullptr;
    }
    return &slots_[head & mask_];
  }
  // Removes the oldest item (front() must not have been null).
  void pop() { head_.store(head_.load(std::memory_order_relaxed) + 1, std::memory_order_release); }
  bool try_pop(T* out) {
    T* item = front();
    if (item == nullptr) return false;
    *out = std::move(*item);
    pop();
    return true;
  }

 private:
  static std::size_t round_up(std::size_t n) {
    std::size_t c = 2;
    while (c < n && c < (std::size_t{1} << 30)) c <<= 1;
    return c;
  }
  static constexpr std::size_t kLine = 64;  // keep the two indices on separate cache lines

  const std::size_t capacity_;
  const std::size_t mask_;
  std::unique_ptr<T[]> slots_;
  alignas(kLine) std::atomic<uint64_t> head_{0};  // next item to read; written by the consumer
  uint64_t tail_cache_ = 0;                       // the consumer's last look at tail_
  alignas(kLine) std::atomic<uint64_t> tail_{0};  // next slot to write; written by the producer
  uint64_t head_cache_ = 0;                       // the producer's last look at head_
};

}  // namespace mt::daemon
