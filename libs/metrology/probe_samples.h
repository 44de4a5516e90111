// The probe tip, frame by frame, from the tracker's pose stream: the poses
// of the probe body (and of a reference body such as ee_body) paired by
// tracker frame number, turned into the tip position in world and in the
// reference body (paper eq. 15: p_world = R_world_probebody p_tip + t).
//
// Tracking streams one sample per requested body per tracker frame, also
// for a body that is not tracked (valid false). A frame is complete when
// every body has a sample of that frame number; a body sample of a newer
// frame ends the older frames, and those left incomplete count as invalid
// (a pose is never paired with another frame's). A frame in which a body
// is not valid gives no tip. Once armed (the measurement has begun: the
// probe is where it is to measure), no tip for longer than lost_timeout_s
// (in the stream's own time) means a body is lost, and that is an error
// naming it and since when. Before that (the operator still on the way to
// the point) an untracked body is only counted.
#ifndef VISFORCE_LIBS_METROLOGY_PROBE_SAMPLES_H_
#define VISFORCE_LIBS_METROLOGY_PROBE_SAMPLES_H_

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <map>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace visforce::metrology {

// One tracker frame's pose of one body.
struct BodyPose {
  std::string body;
  int64_t frame = 0;   // tracker frame number
  double time_s = 0;   // receive time, host monotonic seconds
  bool valid = false;  // tracked in this frame
  Eigen::Isometry3d X_world_body = Eigen::Isometry3d::Identity();
};

// The tip in one tracker frame.
struct ProbeTip {
  int64_t frame = 0;
  double time_s = 0;
  Eigen::Isometry3d X_world_probebody = Eigen::Isometry3d::Identity();
  Eigen::Vector3d p_world_tip = Eigen::Vector3d::Zero();
  // With a reference body: its pose in the same frame and the tip in it.
  Eigen::Isometry3d X_world_body = Eigen::Isometry3d::Identity();
  Eigen::Vector3d p_body_tip = Eigen::Vector3d::Zero();
};

// What one body sample completed.
struct FrameEvent {
  enum Kind {
    kNone,     // the frame is not complete yet
    kTip,      // a frame with every body valid: `tip`
    kInvalid,  // a frame with a body not tracked, or incomplete
  };
  Kind kind = kNone;
  ProbeTip tip;
};

class ProbeTipFrames {
 public:
  // `reference_body` empty = world only.
  ProbeTipFrames(std::string probe_body, const Eigen::Vector3d& p_probebody_tip,
                 std::string reference_body, double lost_timeout_s);

  // Samples of other bodies are ignored. FailedPrecondition, once armed,
  // when a body has been lost longer than lost_timeout_s: `probe_body
  // "probe_body" lost: not tracked for 1.02 s (since frame 1234); keep its
  // markers in the cameras' view`.
  absl::StatusOr<FrameEvent> Add(const BodyPose& pose);
  // From the last tip on, losing a body is an error.
  void Arm() { armed_ = true; }

  int64_t tips() const { return tips_; }
  int64_t invalid_frames() const { return invalid_frames_; }

 private:
  struct Pending {
    std::optional<BodyPose> probe;
    std::optional<BodyPose> body;
  };
  FrameEvent Complete(const Pending& frame);
  absl::Status CheckLost(double now_s) const;

  const std::string probe_body_;
  const Eigen::Vector3d p_probebody_tip_;
  const std::string reference_body_;
  const double lost_timeout_s_;
  std::map<int64_t, Pending> pending_;
  bool armed_ = false;
  std::optional<double> last_tip_time_s_;
  int64_t last_tip_frame_ = 0;
  // Per body: was it valid in the newest frame that had it.
  bool probe_seen_valid_ = false;
  bool body_seen_valid_ = false;
  int64_t tips_ = 0;
  int64_t invalid_frames_ = 0;
};

}  // namespace visforce::metrology

#endif  // VISFORCE_LIBS_METROLOGY_PROBE_SAMPLES_H_
