#include "libs/metrology/probe_samples.h"

#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace visforce::metrology {

ProbeTipFrames::ProbeTipFrames(std::string probe_body,
                               const Eigen::Vector3d& p_probebody_tip,
                               std::string reference_body,
                               double lost_timeout_s)
    : probe_body_(std::move(probe_body)),
      p_probebody_tip_(p_probebody_tip),
      reference_body_(std::move(reference_body)),
      lost_timeout_s_(lost_timeout_s) {}

FrameEvent ProbeTipFrames::Complete(const Pending& frame) {
  FrameEvent event;
  const bool probe_ok = frame.probe.has_value() && frame.probe->valid;
  const bool body_ok = reference_body_.empty() ||
                       (frame.body.has_value() && frame.body->valid);
  if (!probe_ok || !body_ok) {
    ++invalid_frames_;
    event.kind = FrameEvent::kInvalid;
    return event;
  }
  ProbeTip& tip = event.tip;
  tip.frame = frame.probe->frame;
  tip.time_s = frame.probe->time_s;
  tip.X_world_probebody = frame.probe->X_world_body;
  tip.p_world_tip = tip.X_world_probebody * p_probebody_tip_;
  if (!reference_body_.empty()) {
    tip.X_world_body = frame.body->X_world_body;
    tip.p_body_tip = tip.X_world_body.inverse() * tip.p_world_tip;
  }
  ++tips_;
  last_tip_time_s_ = tip.time_s;
  last_tip_frame_ = tip.frame;
  event.kind = FrameEvent::kTip;
  return event;
}

absl::StatusOr<FrameEvent> ProbeTipFrames::Add(const BodyPose& pose) {
  const bool is_probe = pose.body == probe_body_;
  const bool is_body = !reference_body_.empty() && pose.body == reference_body_;
  if (!is_probe && !is_body) return FrameEvent{};
  (is_probe ? probe_seen_valid_ : body_seen_valid_) = pose.valid;

  FrameEvent event;
  // A newer frame ends the older ones: what is still pending is incomplete.
  for (auto it = pending_.begin();
       it != pending_.end() && it->first < pose.frame;) {
    ++invalid_frames_;
    event.kind = FrameEvent::kInvalid;
    it = pending_.erase(it);
  }
  Pending& frame = pending_[pose.frame];
  (is_probe ? frame.probe : frame.body) = pose;
  if (frame.probe.has_value() &&
      (reference_body_.empty() || frame.body.has_value())) {
    const FrameEvent done = Complete(frame);
    pending_.erase(pose.frame);
    if (done.kind == FrameEvent::kTip || event.kind == FrameEvent::kNone) {
      event = done;
    }
  }
  if (absl::Status lost = CheckLost(pose.time_s); !lost.ok()) return lost;
  return event;
}

absl::Status ProbeTipFrames::CheckLost(double now_s) const {
  if (!armed_ || !last_tip_time_s_.has_value()) return absl::OkStatus();
  const double lost_s = now_s - *last_tip_time_s_;
  if (lost_s <= lost_timeout_s_) return absl::OkStatus();
  // Name the body that is not tracked now (the probe if both are not).
  const bool probe_lost = !probe_seen_valid_ || reference_body_.empty() ||
                          body_seen_valid_;
  const std::string& name = probe_lost ? probe_body_ : reference_body_;
  const std::string field = probe_lost ? "probe_body" : "relative_to_body";
  return absl::FailedPreconditionError(absl::StrFormat(
      "%s \"%s\" lost: not tracked for %.2f s (since frame %d); keep its "
      "markers in the cameras' view",
      field, name, lost_s, last_tip_frame_));
}

}  // namespace visforce::metrology
