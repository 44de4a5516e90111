// What visforce-metrology asks of the other services: tracking's rigid
// bodies and pose stream, calibration's probe tip records and pivot solver.
// Errors come back as absl::Status with messages that name the service,
// its address and the request field the caller can fix.
#ifndef VISFORCE_SERVICES_METROLOGY_REMOTE_SERVICES_H_
#define VISFORCE_SERVICES_METROLOGY_REMOTE_SERVICES_H_

#include <grpcpp/channel.h>
#include <grpcpp/client_context.h>

#include <map>
#include <memory>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/synchronization/mutex.h"
#include "absl/time/time.h"
#include "libs/metrology/point_measurement.h"
#include "libs/metrology/probe_samples.h"
#include "visforce/v1/calibration.grpc.pb.h"
#include "visforce/v1/tracking.grpc.pb.h"

namespace visforce::metrology {

// The open pose streams, so that shutdown can end them.
class StreamRegistry {
 public:
  void Add(grpc::ClientContext* context);
  void Remove(grpc::ClientContext* context);
  // Cancels every open stream, and every one opened later.
  void CancelAll();
  bool cancelled() const;

 private:
  mutable absl::Mutex mu_;
  std::set<grpc::ClientContext*> open_ ABSL_GUARDED_BY(mu_);
  bool cancelled_ ABSL_GUARDED_BY(mu_) = false;
};

// One StreamPoses call. Samples from before the call are dropped (judged
// by their wall time): tracking may start a stream with its latest frame.
class PoseStream {
 public:
  PoseStream(v1::TrackingService::Stub& stub,
             const std::vector<std::string>& bodies, absl::Duration deadline,
             std::string address, StreamRegistry& registry);
  ~PoseStream();

  // The next sample; false once the stream has ended (Finish says why).
  bool Next(BodyPose* pose, v1::SampleTime* time);
  // Ends the stream early (Finish is then OK).
  void Cancel();
  // Why the stream ended: OK if cancelled here; UNAVAILABLE naming
  // tracking when it went away or stopped sending before the deadline.
  absl::Status Finish();

 private:
  grpc::ClientContext context_;
  std::unique_ptr<grpc::ClientReader<v1::PoseSample>> reader_;
  const std::string address_;
  StreamRegistry& registry_;
  const absl::Time start_;
  bool cancelled_ = false;
};

class TrackingClient {
 public:
  TrackingClient(std::shared_ptr<grpc::Channel> channel, std::string address,
                 absl::Duration call_timeout);

  // Every name is a rigid body tracking knows; else INVALID_ARGUMENT
  // naming the field (`probe_body: tracking at HOST:PORT has no rigid body
  // "probe"; it has "ee_body", "probe_body"`). UNAVAILABLE when tracking
  // cannot be reached. `bodies` maps request field -> body name.
  absl::Status CheckBodies(const std::map<std::string, std::string>& bodies);

  std::unique_ptr<PoseStream> Stream(const std::vector<std::string>& bodies,
                                     absl::Duration deadline);

  StreamRegistry& registry() { return registry_; }

 private:
  const std::string address_;
  const absl::Duration call_timeout_;
  std::unique_ptr<v1::TrackingService::Stub> stub_;
  StreamRegistry registry_;
};

class CalibrationClient {
 public:
  // `pivot_variance_factor` widens the tip covariance of records for a
  // tracker with correlated noise (PivotTipCovariance).
  CalibrationClient(std::shared_ptr<grpc::Channel> channel, std::string address,
                    absl::Duration call_timeout,
                    double pivot_variance_factor = 1);

  // The probe tip record `id`, or the active one when `id` is empty, with
  // the tip's covariance (PivotTipCovariance over the poses it was solved
  // from, less the trimmed ones; records never change, so it is computed
  // once per record). Errors: FAILED_PRECONDITION when none is active
  // (saying how to make one); NOT_FOUND naming probe_calibration_id for an
  // unknown id; INVALID_ARGUMENT for a record of another kind or another
  // probe body than `probe_body`; UNAVAILABLE when calibration cannot be
  // reached.
  absl::StatusOr<ProbeTipModel> ProbeTip(const std::string& id,
                                         const std::string& probe_body);

  // SolvePivot; a refusal keeps its code, prefixed with who refused.
  absl::StatusOr<v1::SolvePivotResponse> SolvePivot(
      const v1::SolvePivotRequest& request);

 private:
  absl::Status CallError(const grpc::Status& status, absl::string_view what);

  const std::string address_;
  const absl::Duration call_timeout_;
  const double pivot_variance_factor_;
  std::unique_ptr<v1::CalibrationService::Stub> stub_;
  absl::Mutex mu_;
  std::map<std::string, Eigen::Matrix3d> tip_covariance_ ABSL_GUARDED_BY(mu_);
};

}  // namespace visforce::metrology

#endif  // VISFORCE_SERVICES_METROLOGY_REMOTE_SERVICES_H_
