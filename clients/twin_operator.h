// The operator of the cell twin, for scripts/demo and the e2e tests: watches
// a coordinator job and does what its prompts ask through CellSimService
// (the hand that places and pivots the probe), then confirms the steps that
// need a confirmation. The product never calls the twin; this client is the
// twin's stand-in for the person at the cell.
//
// Prompts it understands (services/coordinator/job_runner.cc):
//   PROBE_CALIBRATION  -> PlaceProbe(divot), PivotProbe, ConfirmOperatorStep
//   MEASURE_WORKPIECE / MEASURE_MOUNT, `... the <side> hole "<hole>" ...`
//                      -> PlaceProbe("<side>_<hole>") (metrology's dwell
//                         detection takes the point; no confirmation)
//   FASTEN             -> ConfirmOperatorStep
// Once the measurements are done it takes the probe away (RemoveProbe).
#ifndef VISFORCE_CLIENTS_TWIN_OPERATOR_H_
#define VISFORCE_CLIENTS_TWIN_OPERATOR_H_

#include <grpcpp/channel.h>

#include <functional>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "visforce/v1/cellsim.grpc.pb.h"
#include "visforce/v1/coordinator.grpc.pb.h"

namespace visforce::clients {

struct TwinOperatorOptions {
  std::string divot = "mount_hole_09";  // where the probe is pivoted
  double tremor_m = 0.00002;
};

// The twin hole for a measurement prompt: `put the probe tip into the
// mount hole "hole_03" ...` -> "mount_hole_03". INVALID_ARGUMENT otherwise.
absl::StatusOr<std::string> TwinHoleOfPrompt(absl::string_view prompt);

class TwinOperator {
 public:
  TwinOperator(std::shared_ptr<grpc::Channel> coordinator,
               std::shared_ptr<grpc::Channel> cellsim,
               TwinOperatorOptions options = {});

  // Watches `job_id` from its first event until it ends, acting on each
  // prompt; `on_event` sees every event. Returns the job as it ended, or
  // the first error of the watch or of an action (naming it).
  absl::StatusOr<v1::Job> Run(
      const std::string& job_id,
      const std::function<void(const v1::JobEvent&)>& on_event = {});

 private:
  absl::Status Act(const v1::JobEvent& event);

  std::unique_ptr<v1::CoordinatorService::Stub> coordinator_;
  std::unique_ptr<v1::CellSimService::Stub> cellsim_;
  const TwinOperatorOptions options_;
  bool probe_out_ = false;
};

}  // namespace visforce::clients

#endif  // VISFORCE_CLIENTS_TWIN_OPERATOR_H_
