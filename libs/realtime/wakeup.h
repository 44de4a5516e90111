// Wakes a waiting lower-priority thread from the RSI thread without taking a
// lock (a POSIX semaphore: sem_post neither blocks nor allocates), e.g. the
// thread that copies the published RSI state for the gRPC handlers after
// every telegram. Notifications coalesce: one Wait returns for any number
// of Notify calls since the last.
#ifndef VISFORCE_LIBS_REALTIME_WAKEUP_H_
#define VISFORCE_LIBS_REALTIME_WAKEUP_H_

#include <semaphore.h>

#include <atomic>

#include "absl/time/time.h"

namespace visforce::realtime {

class Wakeup {
 public:
  Wakeup();
  ~Wakeup();
  Wakeup(const Wakeup&) = delete;
  Wakeup& operator=(const Wakeup&) = delete;

  // Any thread, real-time safe.
  void Notify();
  // True when notified within `timeout` (consuming every pending notify),
  // false on timeout.
  bool WaitFor(absl::Duration timeout);

 private:
  sem_t sem_;
  std::atomic<bool> pending_{false};
};

}  // namespace visforce::realtime

#endif  // VISFORCE_LIBS_REALTIME_WAKEUP_H_
