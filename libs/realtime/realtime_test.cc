#include <array>
#include <atomic>
#include <cstdint>
#include <memory>
#include <thread>

#include "gtest/gtest.h"
#include "libs/realtime/mailbox.h"
#include "libs/realtime/seqlock.h"
#include "libs/realtime/spsc_ring.h"
#include "libs/realtime/wakeup.h"

namespace visforce::realtime {
namespace {

// 13 words, not a multiple of anything convenient, all equal when whole.
struct Sample {
  std::array<uint64_t, 12> words{};
  uint32_t tail = 0;
};

TEST(SeqLock, ReadsBackWhatWasWrittenAndCountsVersions) {
  SeqLock<Sample> lock;
  EXPECT_EQ(lock.version(), 0u);
  Sample s;
  s.words.fill(7);
  s.tail = 7;
  lock.Write(s);
  uint64_t version = 0;
  const Sample r = lock.Read(&version);
  EXPECT_EQ(version, 1u);
  EXPECT_EQ(r.words[11], 7u);
  EXPECT_EQ(r.tail, 7u);
}

TEST(SeqLock, ReaderNeverSeesATornValue) {
  SeqLock<Sample> lock;
  std::atomic<bool> done{false}, reading{false};
  std::thread writer([&] {
    while (!reading.load()) std::this_thread::yield();
    Sample s;
    for (uint64_t i = 1; i <= 200000; ++i) {
      s.words.fill(i);
      s.tail = static_cast<uint32_t>(i);
      lock.Write(s);
    }
    done = true;
  });
  uint64_t reads = 0, last = 0;
  reading = true;
  while (!done.load()) {
    const Sample r = lock.Read();
    for (uint64_t w : r.words) ASSERT_EQ(w, r.words[0]);
    ASSERT_EQ(r.tail, static_cast<uint32_t>(r.words[0]));
    ASSERT_GE(r.words[0], last);  // never goes back
    last = r.words[0];
    ++reads;
  }
  writer.join();
  EXPECT_GT(reads, 0u);
  EXPECT_EQ(lock.Read().words[0], 200000u);
}

TEST(SpscRing, KeepsOrderAndRefusesWhenFull) {
  SpscRing<int> ring(3);
  EXPECT_EQ(ring.capacity(), 3u);
  EXPECT_TRUE(ring.Push(1));
  EXPECT_TRUE(ring.Push(2));
  EXPECT_TRUE(ring.Push(3));
  EXPECT_FALSE(ring.Push(4));
  EXPECT_EQ(ring.size(), 3u);
  EXPECT_EQ(ring.Pop(), 1);
  EXPECT_TRUE(ring.Push(4));
  EXPECT_EQ(ring.Pop(), 2);
  EXPECT_EQ(ring.Pop(), 3);
  EXPECT_EQ(ring.Pop(), 4);
  EXPECT_EQ(ring.Pop(), std::nullopt);
}

TEST(SpscRing, TwoThreadsPassEveryElementOnce) {
  SpscRing<uint64_t> ring(64);
  constexpr uint64_t kN = 300000;
  std::thread producer([&] {
    for (uint64_t i = 0; i < kN; ++i) {
      while (!ring.Push(i)) std::this_thread::yield();
    }
  });
  uint64_t expected = 0;
  while (expected < kN) {
    if (std::optional<uint64_t> v = ring.Pop()) {
      ASSERT_EQ(*v, expected);
      ++expected;
    }
  }
  producer.join();
  EXPECT_EQ(ring.Pop(), std::nullopt);
}

TEST(Mailbox, OneSlotHandOff) {
  Mailbox<int> box;
  EXPECT_EQ(box.Take(), nullptr);
  auto a = std::make_unique<int>(1);
  auto b = std::make_unique<int>(2);
  EXPECT_TRUE(box.Post(a));
  EXPECT_EQ(a, nullptr);
  EXPECT_FALSE(box.Post(b));  // full: b stays with the caller
  ASSERT_NE(b, nullptr);
  EXPECT_EQ(*b, 2);
  std::unique_ptr<int> got = box.Take();
  ASSERT_NE(got, nullptr);
  EXPECT_EQ(*got, 1);
  EXPECT_TRUE(box.empty());
  EXPECT_TRUE(box.Post(b));
  EXPECT_EQ(*box.Take(), 2);
}

TEST(Wakeup, NotifyWakesAndCoalesces) {
  Wakeup w;
  EXPECT_FALSE(w.WaitFor(absl::Milliseconds(1)));
  w.Notify();
  w.Notify();
  EXPECT_TRUE(w.WaitFor(absl::Seconds(5)));
  EXPECT_FALSE(w.WaitFor(absl::Milliseconds(1)));  // the two coalesced
  std::atomic<int> published{0};
  std::thread t([&] {
    published = 42;
    w.Notify();
  });
  ASSERT_TRUE(w.WaitFor(absl::Seconds(5)));
  EXPECT_EQ(published.load(), 42);
  t.join();
}

}  // namespace
}  // namespace visforce::realtime
