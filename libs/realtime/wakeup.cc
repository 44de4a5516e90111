#include "libs/realtime/wakeup.h"

#include <cerrno>
#include <ctime>

#include "absl/time/clock.h"

namespace visforce::realtime {

Wakeup::Wakeup() { sem_init(&sem_, /*pshared=*/0, /*value=*/0); }

Wakeup::~Wakeup() { sem_destroy(&sem_); }

void Wakeup::Notify() {
  // Post once per batch: the semaphore's count stays at most 1.
  if (!pending_.exchange(true, std::memory_order_acq_rel)) sem_post(&sem_);
}

bool Wakeup::WaitFor(absl::Duration timeout) {
  timespec deadline = absl::ToTimespec(absl::Now() + timeout);
  while (sem_timedwait(&sem_, &deadline) != 0) {
    if (errno != EINTR) return false;  // ETIMEDOUT
  }
  // Clear before the caller reads what was published: a Notify after this
  // posts again (the next wait returns at once), one before it is covered by
  // the read that follows (the exchange synchronises with its exchange).
  pending_.exchange(false, std::memory_order_acq_rel);
  return true;
}

}  // namespace visforce::realtime
