#include "services/coordinator/coordinator_service.h"

#include <utility>
#include <string>

#include "absl/strings/str_cat.h"
#include "libs/service_kit/config.h"

namespace visforce::coordinator {

CoordinatorOptions DefaultOptions() {
  CoordinatorOptions options;
  auto& server = *options.mutable_server();
  server.set_listen("127.0.0.1:50050");
  server.set_metrics_listen("127.0.0.1:9150");
  options.set_tracking_address("127.0.0.1:50051");
  options.set_sensor_address("127.0.0.1:50052");
  options.set_calibration_address("127.0.0.1:50053");
  options.set_metrology_address("127.0.0.1:50054");
  options.set_planning_address("127.0.0.1:50055");
  options.set_motion_address("127.0.0.1:50056");
  options.set_database_path("visforce-coordinator.db");
  return options;
}

absl::Status ValidateOptions(const CoordinatorOptions& options) {
  for (const auto& [value, field] :
       {std::pair{options.tracking_address(), "tracking_address"},
        std::pair{options.sensor_address(), "sensor_address"},
        std::pair{options.calibration_address(), "calibration_address"},
        std::pair{options.metrology_address(), "metrology_address"},
        std::pair{options.planning_address(), "planning_address"},
        std::pair{options.motion_address(), "motion_address"}}) {
    if (auto s = service_kit::CheckAddress(value, field); !s.ok()) return s;
  }
  if (options.database_path().empty()) {
    return absl::InvalidArgumentError(
        "database_path: empty; name the SQLite file of the job store");
  }
  return absl::OkStatus();
}

absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const CoordinatorOptions& options, service_kit::ServiceHost& host) {
  auto instance =
      std::make_unique<service_kit::OwningInstance<CoordinatorServiceImpl>>(
          options);
  const std::string name = visforce::v1::CoordinatorService::service_full_name();
  host.AddService(&instance->service, name,
                  service_kit::NotBuiltYet(
                      name, "it needs the assembly job engine and its SQLite job store (not built yet; see the issue tracker)"));
  return instance;
}

}  // namespace visforce::coordinator
