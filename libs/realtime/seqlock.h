// Hand-off of a small value from one writer thread to any number of readers
// without locks: the writer never waits, a reader retries while a write is
// in progress (a seqlock). For the RSI thread, which must not block on a
// lock a lower-priority thread can hold (docs/ARCHITECTURE.md, "one RSI
// cycle"): the device stream threads publish their latest sample here and
// the RSI thread reads it, or the RSI thread publishes its state for the
// gRPC handlers.
//
// T must be trivially copyable. Its bytes are stored in relaxed atomic words,
// so a reader racing the writer reads a mix of old and new words, which the
// sequence check discards: no data race in the C++ memory model, no torn
// value ever returned.
#ifndef VISFORCE_LIBS_REALTIME_SEQLOCK_H_
#define VISFORCE_LIBS_REALTIME_SEQLOCK_H_

#include <array>
#include <atomic>
#include <cstdint>
#include <cstring>
#include <type_traits>

namespace visforce::realtime {

template <typename T>
class SeqLock {
  static_assert(std::is_trivially_copyable_v<T>,
                "SeqLock<T> copies T as bytes");

 public:
  SeqLock() { Write(T{}); }
  explicit SeqLock(const T& initial) { Write(initial); }
  SeqLock(const SeqLock&) = delete;
  SeqLock& operator=(const SeqLock&) = delete;

  // One writer thread only. Wait-free.
  void Write(const T& value) {
    std::array<uint64_t, kWords> words{};
    std::memcpy(words.data(), &value, sizeof(T));
    const uint64_t s = seq_.load(std::memory_order_relaxed);
    seq_.store(s + 1, std::memory_order_relaxed);  // odd: write in progress
    std::atomic_thread_fence(std::memory_order_release);
    for (size_t i = 0; i < kWords; ++i) {
      data_[i].store(words[i], std::memory_order_relaxed);
    }
    seq_.store(s + 2, std::memory_order_release);
  }

  // Any thread. Retries while a write is in progress, so it returns a value
  // that was written whole. `version` (optional) receives the number of
  // writes so far, so a reader can tell whether anything new arrived.
  T Read(uint64_t* version = nullptr) const {
    T out;
    uint64_t v;
    while (!TryRead(&out, &v)) {
    }
    if (version != nullptr) *version = v;
    return out;
  }

  // One attempt: false if a write was in progress (nothing changes in *out).
  bool TryRead(T* out, uint64_t* version = nullptr) const {
    const uint64_t s1 = seq_.load(std::memory_order_acquire);
    if (s1 & 1) return false;
    std::array<uint64_t, kWords> words;
    for (size_t i = 0; i < kWords; ++i) {
      words[i] = data_[i].load(std::memory_order_relaxed);
    }
    std::atomic_thread_fence(std::memory_order_acquire);
    if (seq_.load(std::memory_order_relaxed) != s1) return false;
    std::memcpy(static_cast<void*>(out), words.data(), sizeof(T));
    if (version != nullptr) *version = s1 / 2 - 1;  // the constructor wrote once
    return true;
  }

  // Writes so far, not counting the constructor's.
  uint64_t version() const {
    return seq_.load(std::memory_order_acquire) / 2 - 1;
  }

 private:
  static constexpr size_t kWords = (sizeof(T) + 7) / 8;
  std::atomic<uint64_t> seq_{0};
  std::array<std::atomic<uint64_t>, kWords> data_{};
};

}  // namespace visforce::realtime

#endif  // VISFORCE_LIBS_REALTIME_SEQLOCK_H_
