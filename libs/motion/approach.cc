#include "libs/motion/approach.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "libs/geometry/rotation.h"
#include "libs/motion/cartesian.h"
#include "libs/motion/moves.h"

namespace visforce::motion {
namespace {

class ApproachLaw : public MotionLaw {
 public:
  ApproachLaw(const ApproachParams& p, const Joints& start,
              const Eigen::Isometry3d& X_base_tool_start)
      : p_(p), start_(start), X_sp_(X_base_tool_start) {
    if (!p_.closed_loop) have_correction_ = true;  // C = identity
    remaining_m_ = (p_.X_base_tool_target.translation() -
                    X_base_tool_start.translation())
                       .dot(p_.X_base_tool_target.linear().col(2));
  }

  MotionKind kind() const override { return MotionKind::kApproach; }
  const Joints& start_joints() const override { return start_; }
  bool cartesian() const override { return true; }
  MotionPhase phase() const override { return phase_; }

  LawStep Step(const CycleState& s) override;

 private:
  // FK(AIPos) per cycle, newest at history_[head_]: where the robot thought
  // it was when a tracker frame of a given age was exposed.
  static constexpr int kHistory = 64;  // 256 ms at 4 ms
  const Eigen::Isometry3d& FkCyclesAgo(int k) const {
    k = std::clamp(k, 0, history_size_ - 1);
    return history_[(head_ - k + kHistory) % kHistory];
  }
  // Moves the setpoint by the twist (base) over dt: the joints by
  // differential IK from the last setpoint, committed to X_sp_ and
  // out->setpoint, the twist in "tool" returned in v_tool / w_tool; false,
  // with nothing committed, when the IK fails or comes near a singularity.
  bool Advance(const CycleState& s, const Eigen::Vector3d& v_base,
               const Eigen::Vector3d& w_base, double dt, LawStep* out,
               Eigen::Vector3d* v_tool, Eigen::Vector3d* w_tool) {
    const Eigen::Matrix3d Rt = X_sp_.linear().transpose();
    *v_tool = Rt * v_base;
    *w_tool = Rt * w_base;
    const Eigen::Isometry3d X_next = ApplyBodyTwist(X_sp_, *v_tool, *w_tool, dt);
    Joints q{};
    if (!SolveNear(*s.kinematics, *s.cell, X_next, s.commanded, &q) ||
        CheckSingularity(s.cell->kinematics, *s.cell, q) !=
            Singularity::kNone) {
      return false;
    }
    X_sp_ = X_next;
    out->setpoint = q;
    return true;
  }
  // Ends the law failed with the setpoint where it is.
  static LawStep Halt(LawStep out, StopReason reason, double value,
                      double limit, uint64_t ipoc) {
    out.result = MoveResult::kFailed;
    out.stop = StopDetail{reason, value, limit, -1, ipoc};
    return out;
  }

  ApproachParams p_;
  Joints start_;
  Eigen::Isometry3d X_sp_;  // the tool setpoint, in the robot's FK space
  MotionPhase phase_ = MotionPhase::kGuided;
  double time_s_ = 0;
  std::array<Eigen::Isometry3d, kHistory> history_;
  int history_size_ = 0;
  int head_ = -1;
  // The correction at the tool, low-pass filtered: tracked minus FK
  // position, and the rotation vector of R_tracked · R_fk^T, in "base".
  bool have_correction_ = false;
  Eigen::Vector3d c_p_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d c_r_ = Eigen::Vector3d::Zero();
  uint64_t last_frame_ = 0;
  double since_frame_s_ = 0;  // since the last frame that updated C
  double gap_s_ = 0;          // age of the newest valid frame
  double v_axial_ = 0;        // along the goal's tool z, m/s
  double stale_s_ = 0;        // time the wrench has been stale (held)
  bool settled_ = false;      // the wrench has settled before the move
  double quiet_s_ = 0;        // time it has been under half the switch
  double settle_start_s_ = 0;  // when the (last) hold for it began
  // The last guided cycle's remaining distance and lateral error (the
  // start's distance before the first), for the events of a hold.
  double remaining_m_ = 0;
  double lateral_m_ = 0;
  // The last cycle's goal axis and rotation rate (base), for a coast.
  bool have_twist_ = false;
  Eigen::Vector3d z_ = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d w_base_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d v_lateral_ = Eigen::Vector3d::Zero();  // base
};

LawStep ApproachLaw::Step(const CycleState& s) {
  LawStep out;
  out.setpoint = s.commanded;
  const double dt = s.cycle_s;
  const double elapsed = s.cycle_s * std::max(s.cycles, 1);
  time_s_ += elapsed;

  if (absl::StatusOr<Eigen::Isometry3d> fk =
          s.kinematics->Forward(s.measured, s.cell->X_flange_tool);
      fk.ok()) {
    head_ = (head_ + 1) % kHistory;
    history_[head_] = *fk;
    history_size_ = std::min(history_size_ + 1, kHistory);
  }

  // The wrench: present and fresh, or no new motion on it. Slow (the last
  // stretch before the pins), the setpoint holds while it is stale. Faster,
  // a standstill would itself read as a contact (the payload's inertia), so
  // the setpoint coasts on, braking at max_acceleration_mps2 along the last
  // twist; it may only do that beyond the slow zone, where the pins are
  // further than the blind travel (max_speed x max_wrench_gap_s, 1 mm by
  // default). Either way the approach fails once the wrench has been stale
  // longer than max_wrench_gap_s.
  const std::optional<WrenchInput>& w = s.inputs->wrench;
  if (!w.has_value() || !(w->age_s <= p_.max_wrench_age_s)) {
    stale_s_ += elapsed;
    if (w.has_value() && stale_s_ <= p_.max_wrench_gap_s) {
      // In the slow zone (its axial speed, plus a lateral correction of at
      // most slow/max x max_lateral_speed) or slower: hold.
      if (phase_ == MotionPhase::kSlow ||
          std::abs(v_axial_) + v_lateral_.norm() <=
              p_.slow_speed_mps * 1.001) {
        v_axial_ = 0;
        v_lateral_.setZero();
        w_base_.setZero();
        return out;
      }
      if (phase_ == MotionPhase::kGuided && have_twist_) {
        const double a = p_.max_acceleration_mps2;
        v_axial_ -= std::clamp(v_axial_, -a * dt, a * dt);
        v_lateral_ -= ClampNorm(v_lateral_, a * dt);
        Eigen::Vector3d v_tool, w_tool;
        if (Advance(s, v_axial_ * z_ + v_lateral_, w_base_, dt, &out, &v_tool,
                    &w_tool)) {
          return out;
        }
      }
    }
    return Halt(
        out, StopReason::kWrenchStale,
        w.has_value() ? w->age_s : std::numeric_limits<double>::infinity(),
        p_.max_wrench_age_s, s.ipoc);
  }
  stale_s_ = 0;
  const geometry::Wrench c = ContactWrenchInTool(
      *s.kinematics, *s.cell, p_.payload, s.measured, w->F_sensor);
  const double force = c.force.norm();
  const double torque = c.torque.norm();
  out.has_wrench = true;
  out.F_tool = ToVec3(c.force);
  out.T_tool = ToVec3(c.torque);
  out.wrench_age_s = w->age_s;
  out.has_record = true;
  MotionRecord& r = out.record;
  r.kind = MotionKind::kApproach;
  r.F_tool = out.F_tool;
  r.T_tool = out.T_tool;
  r.wrench_age_s = w->age_s;
  r.contact = force > p_.contact_force_n;

  if (force > p_.abort_force_n) {
    r.phase = phase_;
    return Halt(out, StopReason::kForceLimit, force, p_.abort_force_n, s.ipoc);
  }
  if (torque > p_.abort_torque_nm) {
    r.phase = phase_;
    return Halt(out, StopReason::kTorqueLimit, torque, p_.abort_torque_nm,
                s.ipoc);
  }
  if (settled_ && force > p_.contact_force_n &&
      phase_ == MotionPhase::kGuided) {
    // Beyond slow_distance_m the pins are out of reach: a load there is
    // the payload's inertia (a jolt of the robot at speed: on the loaded
    // real-time twin, 10-35 N spikes along z at 20 mm/s; twice, before
    // this, one over 30 N ended the approach "in contact" 20 mm short of
    // the pins) or something in the way. The setpoint stops on this
    // cycle, as for a contact, and holds until the wrench settles again
    // (below); then the approach goes on from rest. A load that stays
    // max_settle_s is taken for a contact, as at the start.
    settled_ = false;
    quiet_s_ = 0;
    settle_start_s_ = time_s_;
    v_axial_ = 0;
    v_lateral_.setZero();
    w_base_.setZero();
  }
  if (!settled_) {
    // Before the first move: the wrench must settle (the move to the
    // stand-off has just stopped the payload, whose inertia the sensor
    // weighs; the pins are tens of millimetres away). Held still
    // meanwhile; a load that stays is taken for what it is. The same
    // after a load beyond the slow zone (above).
    quiet_s_ = force < 0.5 * p_.contact_force_n ? quiet_s_ + elapsed : 0;
    settled_ = quiet_s_ >= p_.settle_s ||
               time_s_ - settle_start_s_ >= p_.max_settle_s;
    if (!settled_) {
      r.phase = phase_;
      r.remaining_m = remaining_m_;
      r.lateral_error_m = lateral_m_;
      r.holding_load = true;
      return out;
    }
  }
  if (force > p_.contact_force_n) {
    // Contact: the setpoint stops on this cycle, stepped back along the
    // axis by the distance the robot trails it (contact_step_back_s at
    // the axial speed), so that the robot comes to rest about where it was
    // when the contact was seen instead of pressing on into the pins by
    // its servo's lag; Insert takes over from there.
    phase_ = MotionPhase::kContact;
    r.phase = phase_;
    out.result = MoveResult::kDone;
    if (have_twist_ && v_axial_ > 0 && p_.contact_step_back_s > 0) {
      Eigen::Vector3d v_tool, w_tool;
      const double back_m = v_axial_ * p_.contact_step_back_s;
      // Near a singularity the setpoint freezes where it is instead.
      if (Advance(s, -(back_m / dt) * z_, Eigen::Vector3d::Zero(), dt, &out,
                  &v_tool, &w_tool)) {
        r.V_tool = ToVec3(v_tool);
      }
    }
    v_axial_ = 0;
    return out;
  }
  if (time_s_ > p_.timeout_s) {
    r.phase = phase_;
    return Halt(out, StopReason::kTimeExceeded, time_s_, p_.timeout_s, s.ipoc);
  }

  // Guidance: the tracked tool against the robot's own FK at the frame's
  // exposure.
  since_frame_s_ += elapsed;
  if (p_.closed_loop) {
    const std::optional<PoseInput>& g = s.inputs->guidance;
    if (g.has_value() && g->valid) {
      gap_s_ = g->age_s;
      out.has_guidance = true;
      out.guidance_age_s = g->age_s;
      r.guidance_age_s = g->age_s;
      if (g->frame != last_frame_ && history_size_ > 0) {
        last_frame_ = g->frame;
        const Eigen::Isometry3d X_tracked = p_.X_world_base.inverse() *
                                            g->X_world_body *
                                            p_.X_tool_eebody.inverse();
        const int back = static_cast<int>(std::lround(g->age_s / dt));
        const Eigen::Isometry3d& X_fk = FkCyclesAgo(back);
        // At the tool: where the tracker sees it minus where the robot
        // thinks it is (a correction about the base origin would turn the
        // tracked body's orientation noise into metres of translation).
        const Eigen::Vector3d cp = X_tracked.translation() - X_fk.translation();
        const Eigen::Vector3d cr =
            geometry::LogSO3(X_tracked.linear() * X_fk.linear().transpose());
        if (!have_correction_) {
          c_p_ = cp;
          c_r_ = cr;
          have_correction_ = true;
        } else {
          const double alpha =
              since_frame_s_ / (p_.correction_time_constant_s + since_frame_s_);
          c_p_ += alpha * (cp - c_p_);
          c_r_ += alpha * (cr - c_r_);
        }
        since_frame_s_ = 0;
      }
    } else {
      gap_s_ += elapsed;
    }
    if (gap_s_ > p_.max_tracking_gap_s) {
      r.phase = phase_;
      return Halt(out, StopReason::kTrackingStale, gap_s_,
                  p_.max_tracking_gap_s, s.ipoc);
    }
    if (have_correction_ && c_p_.norm() > p_.max_correction_m) {
      r.phase = phase_;
      return Halt(out, StopReason::kWorkspaceLimit, c_p_.norm(),
                  p_.max_correction_m, s.ipoc);
    }
    if (!have_correction_) {
      // No frame yet since the start: hold until one comes (or the gap
      // runs out).
      r.phase = phase_;
      return out;
    }
  }

  // The goal in the robot's own space: the target less the correction at
  // the tool (true = FK + c_p, R_true = exp(c_r) R_fk).
  Eigen::Isometry3d G = Eigen::Isometry3d::Identity();
  G.translation() = p_.X_base_tool_target.translation() - c_p_;
  G.linear() = geometry::ExpSO3(-c_r_) * p_.X_base_tool_target.linear();
  const Eigen::Vector3d z = G.linear().col(2);
  const Eigen::Vector3d e = G.translation() - X_sp_.translation();
  const double remaining = e.dot(z);
  const Eigen::Vector3d e_lateral = e - remaining * z;
  const Eigen::Vector3d e_rotation =
      geometry::LogSO3(G.linear() * X_sp_.linear().transpose());
  r.remaining_m = remaining;
  r.lateral_error_m = e_lateral.norm();
  remaining_m_ = remaining;
  lateral_m_ = r.lateral_error_m;
  if (remaining < -p_.overtravel_m) {
    r.phase = phase_;
    return Halt(out, StopReason::kNoContact, -remaining, p_.overtravel_m,
                s.ipoc);
  }

  // Along the axis: max_speed, braking (at max_acceleration) to slow_speed
  // at slow_distance from the target, slow_speed from there on.
  const double a = p_.max_acceleration_mps2;
  const double beyond_slow = remaining - p_.slow_distance_m;
  const double v_goal =
      beyond_slow > 0
          ? std::min(p_.max_speed_mps,
                     std::sqrt(p_.slow_speed_mps * p_.slow_speed_mps +
                               2 * a * beyond_slow))
          : p_.slow_speed_mps;
  v_axial_ += std::clamp(v_goal - v_axial_, -a * dt, a * dt);
  phase_ = beyond_slow > 0 ? MotionPhase::kGuided : MotionPhase::kSlow;
  // Across it: close the lateral and rotational error. In the slow zone
  // the pins may touch any moment: their cones turn a lateral motion into
  // contact force as an axial one does, and a turn about the tool moves
  // holes half a metre away, so the lateral and angular limits slow down
  // with the axial speed (what is left to correct there is mostly the
  // tracker's noise).
  const double zone =
      beyond_slow > 0 ? 1.0 : p_.slow_speed_mps / p_.max_speed_mps;
  const Eigen::Vector3d v_lateral_goal = ClampNorm(
      p_.guidance_gain_per_s * e_lateral, zone * p_.max_lateral_speed_mps);
  v_lateral_ += ClampNorm(v_lateral_goal - v_lateral_, a * dt);
  // The turn's rate changes at most max_angular_acceleration: a step (the
  // first tracker frame's orientation correction, ~2 mrad x 4/s in one
  // cycle) swings the 30 kg payload 0.3 m out and read as a 31-42 N
  // "contact" at the stand-off.
  const Eigen::Vector3d w_goal = ClampNorm(
      p_.guidance_gain_per_s * e_rotation, zone * p_.max_angular_speed_rad_s);
  const Eigen::Vector3d w_base =
      w_base_ + ClampNorm(w_goal - w_base_,
                          p_.max_angular_acceleration_rad_s2 * dt);
  Eigen::Vector3d v_tool, w_tool;
  if (!Advance(s, v_axial_ * z + v_lateral_, w_base, dt, &out, &v_tool,
               &w_tool)) {
    r.phase = phase_;
    return Halt(out, StopReason::kSingularity, 0, 0, s.ipoc);
  }
  z_ = z;
  w_base_ = w_base;
  have_twist_ = true;
  r.phase = phase_;
  r.V_tool = ToVec3(v_tool);
  r.W_tool = ToVec3(w_tool);
  return out;
}


absl::Status CheckRigid(const Eigen::Isometry3d& X, const char* name) {
  if (!X.translation().allFinite()) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": the translation is not finite"));
  }
  return geometry::CheckRotation(X.linear(), name);
}

}  // namespace

absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareApproach(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const ApproachParams& p) {
  for (const auto& [X, name] : {
           std::pair{&p.X_base_tool_target, "X_base_tool_target"},
           {&p.X_world_base, "X_world_base"},
           {&p.X_tool_eebody, "X_tool_eebody"},
       }) {
    if (absl::Status s = CheckRigid(*X, name); !s.ok()) {
      return absl::InvalidArgumentError(s.message());
    }
  }
  for (const auto& [v, name] : {
           std::pair{p.contact_force_n, "contact_force_n"},
           {p.max_speed_mps, "max_speed_mps"},
           {p.slow_speed_mps, "slow_speed_mps"},
           {p.slow_distance_m, "slow_distance_m"},
           {p.max_acceleration_mps2, "max_acceleration_mps2"},
           {p.max_angular_acceleration_rad_s2,
            "max_angular_acceleration_rad_s2"},
           {p.guidance_gain_per_s, "guidance_gain_per_s"},
           {p.max_lateral_speed_mps, "max_lateral_speed_mps"},
           {p.max_angular_speed_rad_s, "max_angular_speed_rad_s"},
           {p.correction_time_constant_s, "correction_time_constant_s"},
           {p.max_correction_m, "max_correction_m"},
           {p.max_tracking_gap_s, "max_tracking_gap_s"},
           {p.max_wrench_age_s, "max_wrench_age_s"},
           {p.max_wrench_gap_s, "max_wrench_gap_s"},
           {p.abort_force_n, "abort_force_n"},
           {p.abort_torque_nm, "abort_torque_nm"},
           {p.overtravel_m, "overtravel_m"},
           {p.settle_s, "settle_s"},
           {p.max_settle_s, "max_settle_s"},
           {p.timeout_s, "timeout_s"},
       }) {
    if (absl::Status s = CheckPositive(v, name); !s.ok()) return s;
  }
  if (p.slow_speed_mps > p.max_speed_mps) {
    return absl::InvalidArgumentError(absl::StrCat(
        "slow_speed_mps: ", p.slow_speed_mps, " m/s is above max_speed_mps (",
        p.max_speed_mps, " m/s)"));
  }
  if (!(p.contact_step_back_s >= 0 &&
        p.contact_step_back_s <= ApproachParams::kMaxContactStepBackS)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "contact_step_back_s: ", p.contact_step_back_s, " s must lie in [0, ",
        ApproachParams::kMaxContactStepBackS,
        "] (the servo's lag plus a cycle; 0 freezes the setpoint at the "
        "contact)"));
  }
  if (p.contact_force_n >= p.abort_force_n) {
    return absl::InvalidArgumentError(absl::StrCat(
        "contact_force_n: ", p.contact_force_n,
        " N must be below abort_force_n (", p.abort_force_n, " N)"));
  }
  if (absl::Status s = CheckPayloadFinite(p.payload); !s.ok()) return s;
  absl::StatusOr<CartesianStart> start = PrepareCartesianStart(cell, snapshot);
  if (!start.ok()) return start.status();
  kinematics::IkOptions ik;
  ik.X_flange_tool = cell.X_flange_tool;
  if (absl::Status s = start->kin.CheckReachable(p.X_base_tool_target, ik);
      !s.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat("X_base_tool_target is unreachable: ", s.message()));
  }
  const Eigen::Isometry3d& X_start = start->X_base_tool;
  const Eigen::Vector3d z = p.X_base_tool_target.linear().col(2);
  const double axial =
      (p.X_base_tool_target.translation() - X_start.translation()).dot(z);
  if (!(axial > 0)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "X_base_tool_target is %.1f mm behind the tool along its z (the "
        "approach axis): start from a stand-off in front of the target",
        -axial * 1e3));
  }
  return std::make_unique<ApproachLaw>(p, snapshot.commanded, X_start);
}

}  // namespace visforce::motion
