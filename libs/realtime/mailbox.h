// A one-slot hand-off of an owned object from any thread to the RSI thread,
// lock-free: a gRPC handler builds a command (allocating and validating off
// the real-time thread) and posts it; the RSI thread takes it at the start
// of its next cycle. Post fails while the slot is still full, so a caller
// retries or refuses; it never blocks the taker.
//
// The taker becomes the owner. A real-time taker should not free what it
// took (freeing may take the allocator's lock): hand finished objects back
// through an SpscRing to a lower-priority thread.
#ifndef VISFORCE_LIBS_REALTIME_MAILBOX_H_
#define VISFORCE_LIBS_REALTIME_MAILBOX_H_

#include <atomic>
#include <memory>

namespace visforce::realtime {

template <typename T>
class Mailbox {
 public:
  Mailbox() = default;
  Mailbox(const Mailbox&) = delete;
  Mailbox& operator=(const Mailbox&) = delete;
  ~Mailbox() { delete slot_.exchange(nullptr, std::memory_order_acq_rel); }

  // Any thread. On a full slot returns false and gives `value` back
  // untouched (still owned by the caller).
  bool Post(std::unique_ptr<T>& value) {
    T* expected = nullptr;
    if (!slot_.compare_exchange_strong(expected, value.get(),
                                       std::memory_order_acq_rel)) {
      return false;
    }
    value.release();
    return true;
  }

  // The taking thread. nullptr when empty; wait-free.
  std::unique_ptr<T> Take() {
    if (slot_.load(std::memory_order_relaxed) == nullptr) return nullptr;
    return std::unique_ptr<T>(
        slot_.exchange(nullptr, std::memory_order_acq_rel));
  }

  bool empty() const { return slot_.load(std::memory_order_acquire) == nullptr; }

 private:
  std::atomic<T*> slot_{nullptr};
};

}  // namespace visforce::realtime

#endif  // VISFORCE_LIBS_REALTIME_MAILBOX_H_
