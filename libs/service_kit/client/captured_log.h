// Test support: the lines spdlog logs (from any thread) while a
// CapturedLog lives, for tests that a fault is logged once with its reason.
#ifndef VISFORCE_LIBS_SERVICE_KIT_CLIENT_CAPTURED_LOG_H_
#define VISFORCE_LIBS_SERVICE_KIT_CLIENT_CAPTURED_LOG_H_

#include <memory>
#include <string>

#include "spdlog/sinks/ringbuffer_sink.h"
#include "spdlog/spdlog.h"

namespace visforce::service_kit::client {

class CapturedLog {
 public:
  CapturedLog()
      : sink_(std::make_shared<spdlog::sinks::ringbuffer_sink_mt>(1024)),
        previous_(spdlog::default_logger()) {
    spdlog::set_default_logger(std::make_shared<spdlog::logger>("test", sink_));
  }
  ~CapturedLog() { spdlog::set_default_logger(previous_); }
  CapturedLog(const CapturedLog&) = delete;
  CapturedLog& operator=(const CapturedLog&) = delete;

  // How many lines contain `needle`.
  int Count(const std::string& needle) const {
    int n = 0;
    for (const std::string& line : sink_->last_formatted()) {
      if (line.find(needle) != std::string::npos) ++n;
    }
    return n;
  }

 private:
  std::shared_ptr<spdlog::sinks::ringbuffer_sink_mt> sink_;
  std::shared_ptr<spdlog::logger> previous_;
};

}  // namespace visforce::service_kit::client

#endif  // VISFORCE_LIBS_SERVICE_KIT_CLIENT_CAPTURED_LOG_H_
