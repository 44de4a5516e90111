// A bounded single-producer single-consumer queue, lock-free, with its
// storage allocated once at construction: the RSI thread pushes records
// (e.g. the insertion's force/velocity samples) that a lower-priority thread
// drains, or a non-real-time thread hands back objects the RSI thread must
// not free. Push never waits: on a full ring it returns false (the producer
// counts the drop).
#ifndef VISFORCE_LIBS_REALTIME_SPSC_RING_H_
#define VISFORCE_LIBS_REALTIME_SPSC_RING_H_

#include <atomic>
#include <cstddef>
#include <optional>
#include <utility>
#include <vector>

namespace visforce::realtime {

template <typename T>
class SpscRing {
 public:
  // Holds up to `capacity` elements (>= 1).
  explicit SpscRing(size_t capacity) : slots_(capacity + 1) {}
  SpscRing(const SpscRing&) = delete;
  SpscRing& operator=(const SpscRing&) = delete;

  // Producer thread only. False (and `value` untouched) when full.
  bool Push(T value) {
    const size_t head = head_.load(std::memory_order_relaxed);
    const size_t next = head + 1 == slots_.size() ? 0 : head + 1;
    if (next == tail_.load(std::memory_order_acquire)) return false;
    slots_[head] = std::move(value);
    head_.store(next, std::memory_order_release);
    return true;
  }

  // Consumer thread only. std::nullopt when empty.
  std::optional<T> Pop() {
    const size_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) return std::nullopt;
    std::optional<T> out(std::move(slots_[tail]));
    slots_[tail] = T{};
    tail_.store(tail + 1 == slots_.size() ? 0 : tail + 1,
                std::memory_order_release);
    return out;
  }

  size_t capacity() const { return slots_.size() - 1; }
  // Approximate when the other side is active.
  size_t size() const {
    const size_t h = head_.load(std::memory_order_acquire);
    const size_t t = tail_.load(std::memory_order_acquire);
    return h >= t ? h - t : h + slots_.size() - t;
  }

 private:
  std::vector<T> slots_;
  alignas(64) std::atomic<size_t> head_{0};  // next slot to write
  alignas(64) std::atomic<size_t> tail_{0};  // next slot to read
};

}  // namespace visforce::realtime

#endif  // VISFORCE_LIBS_REALTIME_SPSC_RING_H_
