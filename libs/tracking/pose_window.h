// A window of tracked poses of one rigid body, averaged with stability
// statistics (tracking service GetPose), and the check of a marker layout
// (DefineRigidBody).
#ifndef VISFORCE_LIBS_TRACKING_POSE_WINDOW_H_
#define VISFORCE_LIBS_TRACKING_POSE_WINDOW_H_

#include <cstdint>
#include <deque>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace visforce::tracking {

struct PoseSample {
  double receive_time_s = 0;  // host monotonic clock
  int64_t frame_number = 0;
  bool valid = false;
  Eigen::Isometry3d X_world_body = Eigen::Isometry3d::Identity();
  double mean_marker_error_m = 0;
};

struct AveragedPose {
  Eigen::Isometry3d X_world_body = Eigen::Isometry3d::Identity();
  uint32_t samples = 0;
  uint32_t invalid_frames = 0;
  // Per world axis, metres.
  Eigen::Vector3d position_stddev_m = Eigen::Vector3d::Zero();
  // Root-mean-square angle of the samples from the mean rotation, radians.
  double rotation_stddev_rad = 0;
  double mean_marker_error_m = 0;
  const PoseSample* last = nullptr;  // newest sample in the window
};

struct AverageCriteria {
  double window_s = 1.0;
  uint32_t min_samples = 30;
  double max_position_stddev_m = 0.5e-3;
  double max_rotation_stddev_rad = 0.002;
};

// Marker error limit of a body whose definition sets none, metres.
constexpr double kDefaultMaxMeanMarkerError_m = 2e-3;

// Whether a tracker's frame of a body counts as a valid sample: the tracker
// tracked it and its mean marker error is within `max_mean_marker_error_m`
// (0 = kDefaultMaxMeanMarkerError_m).
bool SampleValid(bool tracking_valid, double mean_marker_error_m,
                 double max_mean_marker_error_m);

// Keeps the samples of the last `capacity_s` seconds.
class PoseWindow {
 public:
  explicit PoseWindow(double capacity_s) : capacity_s_(capacity_s) {}

  void Add(const PoseSample& sample);

  // Newest sample, or nullptr.
  const PoseSample* Latest() const;
  // Calls `f` on each kept sample, oldest first.
  void ForEach(absl::FunctionRef<void(const PoseSample&)> f) const;

  // Average of the valid samples received in (now - window, now].
  // FailedPrecondition, naming `body`, if there are fewer than min_samples
  // valid ones or the spread exceeds the limits (the body moved, or is
  // poorly seen); the message gives the measured numbers.
  absl::StatusOr<AveragedPose> Average(const std::string& body, double now_s,
                                       const AverageCriteria& criteria) const;

 private:
  double capacity_s_;
  std::deque<PoseSample> samples_;
};

// A marker layout a tracker can label: at least 3 finite markers, not
// collinear, and every two inter-marker distances differing by at least
// `min_distance_difference_m`. FailedPrecondition names the markers.
absl::Status CheckMarkerLayout(const std::vector<Eigen::Vector3d>& markers,
                               double min_distance_difference_m);

}  // namespace visforce::tracking

#endif  // VISFORCE_LIBS_TRACKING_POSE_WINDOW_H_
