#include "services/metrology/metrology_service.h"

#include <string>

#include "absl/strings/str_cat.h"
#include "libs/service_kit/config.h"

namespace visforce::metrology {

MetrologyOptions DefaultOptions() {
  MetrologyOptions options;
  auto& server = *options.mutable_server();
  server.set_listen("127.0.0.1:50054");
  server.set_metrics_listen("127.0.0.1:9154");
  options.set_tracking_address("127.0.0.1:50051");
  options.set_calibration_address("127.0.0.1:50053");
  options.set_database_path("visforce-metrology.db");
  return options;
}

absl::Status ValidateOptions(const MetrologyOptions& options) {
  if (auto s = service_kit::CheckAddress(options.tracking_address(),
                                        "tracking_address");
      !s.ok()) {
    return s;
  }
  if (auto s = service_kit::CheckAddress(options.calibration_address(),
                                        "calibration_address");
      !s.ok()) {
    return s;
  }
  if (options.database_path().empty()) {
    return absl::InvalidArgumentError(
        "database_path: empty; name the SQLite file of the point-set store");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const MetrologyOptions& options, service_kit::ServiceHost& host) {
  auto instance =
      std::make_unique<service_kit::OwningInstance<MetrologyServiceImpl>>(
          options);
  const std::string name = visforce::v1::MetrologyService::service_full_name();
  host.AddService(&instance->service, name,
                  service_kit::NotBuiltYet(
                      name, "it needs live tracking (issue #3) and the probe calibration (issue #4)"));
  return instance;
}

}  // namespace visforce::metrology
