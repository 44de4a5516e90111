// visforce-coordinator: options, their checks, and the gRPC service.
#ifndef VISFORCE_SERVICES_COORDINATOR_COORDINATOR_SERVICE_H_
#define VISFORCE_SERVICES_COORDINATOR_COORDINATOR_SERVICE_H_

#include <memory>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "libs/service_kit/service_host.h"
#include "libs/service_kit/service_main.h"
#include "services/coordinator/cell_services.h"
#include "services/coordinator/coordinator_options.pb.h"
#include "services/coordinator/job_runner.h"
#include "services/coordinator/job_store.h"
#include "visforce/v1/coordinator.grpc.pb.h"

namespace visforce::coordinator {

// Limits of the request strings (INVALID_ARGUMENT naming the field).
inline constexpr size_t kMaxJobIdLength = 64;
inline constexpr size_t kMaxNoteLength = 1024;  // reason, note

// Built-in defaults: loopback addresses and the default ports of README.md.
CoordinatorOptions DefaultOptions();

// Checked once at start-up; the message names the offending field.
absl::Status ValidateOptions(const CoordinatorOptions& options);

// The CoordinatorService handlers: check, call the store or the runner,
// reply (coordinator.proto says what each RPC promises).
class CoordinatorServiceImpl final : public visforce::v1::CoordinatorService::Service {
 public:
  // `cell` is what the jobs call (RemoteCellServices in the binary).
  CoordinatorServiceImpl(const CoordinatorOptions& options,
                         std::unique_ptr<JobStore> store,
                         std::unique_ptr<CellServices> cell,
                         service_kit::Metrics* metrics);
  ~CoordinatorServiceImpl() override;

  // Marks jobs a crash left running as interrupted and stops the robot.
  absl::Status Recover();
  // Ends WatchJob streams and the worker (a running job is interrupted).
  void Shutdown();

  grpc::Status CreateJob(grpc::ServerContext* context,
                         const v1::CreateJobRequest* request,
                         v1::Job* response) override;
  grpc::Status StartJob(grpc::ServerContext* context,
                        const v1::StartJobRequest* request,
                        v1::Job* response) override;
  grpc::Status WatchJob(grpc::ServerContext* context,
                        const v1::WatchJobRequest* request,
                        grpc::ServerWriter<v1::JobEvent>* writer) override;
  grpc::Status GetJob(grpc::ServerContext* context,
                      const v1::GetJobRequest* request,
                      v1::Job* response) override;
  grpc::Status ListJobs(grpc::ServerContext* context,
                        const v1::ListJobsRequest* request,
                        v1::ListJobsResponse* response) override;
  grpc::Status AbortJob(grpc::ServerContext* context,
                        const v1::AbortJobRequest* request,
                        v1::Job* response) override;
  grpc::Status ConfirmOperatorStep(grpc::ServerContext* context,
                                   const v1::ConfirmOperatorStepRequest* request,
                                   v1::Job* response) override;
  grpc::Status GetJobReport(grpc::ServerContext* context,
                            const v1::GetJobReportRequest* request,
                            v1::JobReport* response) override;

  JobStore& store() { return *store_; }

 private:
  const CoordinatorOptions options_;
  std::unique_ptr<JobStore> store_;
  std::unique_ptr<CellServices> cell_;
  JobRunner runner_;
  std::atomic<bool> shutdown_{false};
};

// Builds the service and registers it with `host`.
absl::StatusOr<std::unique_ptr<service_kit::ServiceInstance>> Create(
    const CoordinatorOptions& options, service_kit::ServiceHost& host);

}  // namespace visforce::coordinator

#endif  // VISFORCE_SERVICES_COORDINATOR_COORDINATOR_SERVICE_H_
