# Lock-free hand-off between the RSI thread and the rest: no gRPC, no locks
# the real-time thread could wait on.
visforce_library(visforce_realtime
  SOURCES wakeup.cc
  HEADERS mailbox.h seqlock.h spsc_ring.h wakeup.h
  DEPS absl::time Threads::Threads)

visforce_test(realtime_test
  SOURCES realtime_test.cc
  DEPS visforce_realtime)
