#include "libs/motion/insert.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "libs/motion/cartesian.h"
#include "libs/motion/moves.h"

namespace visforce::motion {
namespace {

class InsertLaw : public MotionLaw {
 public:
  InsertLaw(const InsertParams& p, const Joints& start,
            const Eigen::Isometry3d& X_base_tool_start)
      : p_(p), start_(start), X_start_(X_base_tool_start),
        X_sp_(X_base_tool_start) {
    if (p_.max_stroke_m <= 0) {
      p_.max_stroke_m = p_.seat_depth_m + 2 * p_.seat_depth_tolerance_m;
    }
  }

  MotionKind kind() const override { return MotionKind::kInsert; }
  const Joints& start_joints() const override { return start_; }
  bool cartesian() const override { return true; }
  MotionPhase phase() const override { return phase_; }

  LawStep Step(const CycleState& s) override;

 private:
  // Begins the retraction; the law fails with `stop` once it is done.
  void Abort(const StopDetail& stop) {
    stop_ = stop;
    phase_ = MotionPhase::kBackingOff;
    backoff_from_ = depth_;
  }

  InsertParams p_;
  Joints start_;
  Eigen::Isometry3d X_start_;
  Eigen::Isometry3d X_sp_;  // the tool setpoint, in the robot's FK space
  MotionPhase phase_ = MotionPhase::kInserting;
  StopDetail stop_;
  double time_s_ = 0;
  double depth_ = 0;  // setpoint travel along the start's tool z
  double backoff_from_ = 0;
  bool complying_ = false;
  bool filter_started_ = false;
  bool passed_lead_in_ = false;  // the holes are on the shanks
  double quiet_s_ = 0;           // time without a side load or tilt torque
  Eigen::Vector3d F_ = Eigen::Vector3d::Zero();  // filtered contact wrench
  Eigen::Vector3d T_ = Eigen::Vector3d::Zero();
  double seated_s_ = 0;
  double blocked_s_ = 0;
  double progress_depth_ = 0;  // depth at the last progress mark
  double progress_s_ = 0;      // time since it
  Eigen::Vector3d v_prev_ = Eigen::Vector3d::Zero();  // last commanded twist
  Eigen::Vector3d omega_prev_ = Eigen::Vector3d::Zero();
};

LawStep InsertLaw::Step(const CycleState& s) {
  LawStep out;
  out.setpoint = s.commanded;
  const double dt = s.cycle_s;
  time_s_ += dt;

  // The wrench: present and fresh, or stop where we are.
  const std::optional<WrenchInput>& w = s.inputs->wrench;
  if (!w.has_value() || !(w->age_s <= p_.max_wrench_age_s)) {
    out.result = MoveResult::kFailed;
    out.stop = StopDetail{StopReason::kWrenchStale,
                          w.has_value() ? w->age_s
                                        : std::numeric_limits<double>::infinity(),
                          p_.max_wrench_age_s, -1, s.ipoc};
    return out;
  }
  const geometry::Wrench c = ContactWrenchInTool(
      *s.kinematics, *s.cell, p_.payload, s.commanded, w->F_sensor);
  // First-order low-pass (the first sample initialises it).
  const double alpha =
      p_.wrench_filter_s > 0 ? dt / (p_.wrench_filter_s + dt) : 1.0;
  if (!filter_started_) {
    F_ = c.force;
    T_ = c.torque;
    filter_started_ = true;
  } else {
    F_ += alpha * (c.force - F_);
    T_ += alpha * (c.torque - T_);
  }
  const Eigen::Vector3d& F = F_;
  const Eigen::Vector3d& T = T_;
  const double push = -F.z();  // onto the mount
  // The axial admittance acts on the raw push: the face's stiffness leaves
  // no room for a filter's delay.
  const double push_raw = -c.force.z();
  const double side = std::hypot(F.x(), F.y());
  const double torque = T.norm();
  out.has_wrench = true;
  out.F_tool = ToVec3(F);
  out.T_tool = ToVec3(T);
  out.wrench_age_s = w->age_s;

  Eigen::Vector3d v = Eigen::Vector3d::Zero();  // tool frame
  Eigen::Vector3d omega = Eigen::Vector3d::Zero();
  if (phase_ == MotionPhase::kBackingOff) {
    v.z() = -p_.backoff_speed_mps;
  } else {
    // Abort limits, stroke, time.
    if (F.norm() > p_.abort_force_n) {
      Abort({StopReason::kForceLimit, F.norm(), p_.abort_force_n, -1, s.ipoc});
    } else if (torque > p_.abort_torque_nm) {
      Abort({StopReason::kTorqueLimit, torque, p_.abort_torque_nm, -1,
             s.ipoc});
    } else if (depth_ > p_.max_stroke_m) {
      Abort({StopReason::kStrokeExceeded, depth_, p_.max_stroke_m, -1,
             s.ipoc});
    } else if (time_s_ > p_.timeout_s) {
      Abort({StopReason::kTimeExceeded, time_s_, p_.timeout_s, -1, s.ipoc});
    }
    if (phase_ == MotionPhase::kBackingOff) {
      v.z() = -p_.backoff_speed_mps;
    } else {
      // Axial admittance towards the push force.
      const double earliest_seat = p_.seat_depth_m - p_.seat_depth_tolerance_m;
      const bool seat_zone = depth_ >= earliest_seat - p_.seat_zone_m;
      const double gain =
          seat_zone ? p_.seat_axial_gain_mps_per_n : p_.axial_gain_mps_per_n;
      // Past the lead-in (deeper than its length, or off a cone the law
      // rode down) the hole slides along the shank: nothing to feel until
      // the faces meet, so it may go faster.
      // (and nothing touching for a while: a tilted face brings its second
      // pin onto its cone later).
      const bool touching = side > p_.follow_force_n ||
                            std::hypot(T.x(), T.y()) > p_.follow_torque_nm;
      quiet_s_ = touching ? 0 : quiet_s_ + dt;
      passed_lead_in_ = depth_ >= p_.lead_in_length_m && quiet_s_ >= 0.2;
      const double cap =
          seat_zone ? p_.seat_speed_mps
                    : (passed_lead_in_ ? p_.shank_speed_mps : p_.max_speed_mps);
      v.z() = push < p_.follow_force_n && !seat_zone
                  ? cap
                  : std::clamp(gain * (p_.insertion_force_n - push_raw),
                               -p_.backoff_speed_mps, cap);
      // Compliance across z above the response thresholds.
      if (side > p_.force_threshold_n || torque > p_.torque_threshold_nm) {
        complying_ = true;
      } else if (side < p_.release_fraction * p_.force_threshold_n &&
                 torque < p_.release_fraction * p_.torque_threshold_nm) {
        complying_ = false;
      }
      if (complying_) {
        v.x() = p_.lateral_gain_mps_per_n * F.x();
        v.y() = p_.lateral_gain_mps_per_n * F.y();
        omega = Eigen::Vector3d(p_.tilt_gain_rad_s_per_nm * T.x(),
                                p_.tilt_gain_rad_s_per_nm * T.y(),
                                p_.angular_gain_rad_s_per_nm * T.z());
      }
      // Unload a leading pin: its push on the cone turns the face about an
      // in-plane axis; turning with that torque brings the lagging pin in
      // (the tilt closes while the pins are still on their cones).
      const double tilt = std::hypot(T.x(), T.y());
      if (!seat_zone && tilt > p_.follow_torque_nm) {
        omega.x() += p_.tilt_follow_gain_rad_s_per_nm * T.x();
        omega.y() += p_.tilt_follow_gain_rad_s_per_nm * T.y();
      }
      // Riding a lead-in: slide along the cone (its tangent, from the side
      // load's direction and the cone's half-angle) at the axial cap, while
      // an admittance along the side load holds it near follow_force_n.
      if (side > p_.follow_force_n) {
        const double beta = p_.lead_in_half_angle_rad;
        const double excess = push - (p_.insertion_force_n +
                                      p_.seat_force_tolerance_n);
        const double scale =
            std::clamp(1.0 - excess / p_.seat_force_tolerance_n, 0.0, 1.0);
        const double vt = cap * scale;
        const Eigen::Vector3d dir(F.x() / side, F.y() / side, 0);
        const double vn = p_.lateral_gain_mps_per_n * (side - p_.follow_force_n);
        v.z() = std::max(v.z(), vt * std::cos(beta));
        const double vl = p_.follow_lead * vt * std::sin(beta) + vn;
        v.x() += vl * dir.x();
        v.y() += vl * dir.y();
        if (p_.guide_radius_m > 0 && std::abs(T.z()) > p_.follow_torque_nm) {
          omega.z() += std::copysign(vt * std::sin(beta) / p_.guide_radius_m,
                                     T.z());
        }
      }
      {
        const Eigen::Vector3d vxy = ClampNorm(Eigen::Vector3d(v.x(), v.y(), 0),
                                              p_.max_lateral_speed_mps);
        v.x() = vxy.x();
        v.y() = vxy.y();
        omega = ClampNorm(omega, p_.max_angular_speed_rad_s);
      }
      // Seated, blocked, stuck.
      const bool at_push =
          std::abs(push - p_.insertion_force_n) <= p_.seat_force_tolerance_n;
      const bool deep_enough = depth_ >= earliest_seat;
      seated_s_ = at_push && deep_enough ? seated_s_ + dt : 0;
      const bool blocked = push >= p_.insertion_force_n -
                                       p_.seat_force_tolerance_n &&
                           !deep_enough && side < p_.side_load_n;
      blocked_s_ = blocked ? blocked_s_ + dt : 0;
      if (depth_ - progress_depth_ >= p_.min_progress_m) {
        progress_depth_ = depth_;
        progress_s_ = 0;
      } else {
        progress_s_ += dt;
      }
      phase_ = seat_zone ? MotionPhase::kSeating : MotionPhase::kInserting;
      if (seated_s_ >= p_.seat_dwell_s) {
        phase_ = MotionPhase::kSeated;
        out.result = MoveResult::kDone;
        v.setZero();
        omega.setZero();
      } else if (blocked_s_ >= p_.blocked_dwell_s) {
        Abort({StopReason::kBeyondCapture, depth_, earliest_seat, -1,
               s.ipoc});
        v = Eigen::Vector3d(0, 0, -p_.backoff_speed_mps);
        omega.setZero();
      } else if (!deep_enough && progress_s_ >= p_.no_progress_s) {
        Abort({StopReason::kNoProgress, depth_, earliest_seat, -1, s.ipoc});
        v = Eigen::Vector3d(0, 0, -p_.backoff_speed_mps);
        omega.setZero();
      }
    }
  }

  // Bounded accelerations: the sensor weighs the payload's inertia too
  // (30 kg at 1 m/s^2 reads as 30 N), so a step in the commanded speed
  // would read as a contact.
  {
    const double dv = p_.max_acceleration_mps2 * dt;
    const double dw = p_.max_angular_acceleration_rad_s2 * dt;
    v = v_prev_ + ClampNorm(v - v_prev_, dv);
    omega = omega_prev_ + ClampNorm(omega - omega_prev_, dw);
    v_prev_ = v;
    omega_prev_ = omega;
  }
  // Integrate the setpoint (a body twist in the tool frame) and solve it.
  const Eigen::Isometry3d X_next = ApplyBodyTwist(X_sp_, v, omega, dt);
  Joints q{};
  if (!SolveNear(*s.kinematics, *s.cell, X_next, s.commanded, &q)) {
    out.result = MoveResult::kFailed;
    out.stop = StopDetail{StopReason::kSingularity, 0, 0, -1, s.ipoc};
    return out;
  }
  X_sp_ = X_next;
  depth_ = (X_sp_.translation() - X_start_.translation())
               .dot(X_start_.linear().col(2));
  out.setpoint = q;
  if (phase_ == MotionPhase::kBackingOff &&
      backoff_from_ - depth_ >= p_.backoff_m) {
    out.result = MoveResult::kFailed;
    out.stop = stop_;
  } else if (phase_ == MotionPhase::kBackingOff) {
    out.stop = stop_;
  }

  out.has_record = true;
  MotionRecord& r = out.record;
  r.kind = MotionKind::kInsert;
  r.phase = phase_;
  r.F_tool = out.F_tool;
  r.T_tool = out.T_tool;
  r.V_tool = ToVec3(v);
  r.W_tool = ToVec3(omega);
  r.depth_m = depth_;
  r.wrench_age_s = w->age_s;
  r.contact = side > p_.force_threshold_n || torque > p_.torque_threshold_nm ||
              push > p_.seat_force_tolerance_n;
  r.seated = phase_ == MotionPhase::kSeated;
  return out;
}

absl::Status Positive(double v, const char* name) {
  if (std::isfinite(v) && v > 0) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat(name, ": ", v, " must be > 0"));
}

}  // namespace

absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareInsert(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const InsertParams& p) {
  for (const auto& [v, name] : {
           std::pair{p.seat_depth_m, "seat_depth_m"},
           {p.seat_depth_tolerance_m, "seat_depth_tolerance_m"},
           {p.insertion_force_n, "insertion_force_n"},
           {p.force_threshold_n, "force_threshold_n"},
           {p.torque_threshold_nm, "torque_threshold_nm"},
           {p.release_fraction, "release_fraction"},
           {p.abort_force_n, "abort_force_n"},
           {p.abort_torque_nm, "abort_torque_nm"},
           {p.max_speed_mps, "max_speed_mps"},
           {p.shank_speed_mps, "shank_speed_mps"},
           {p.lead_in_length_m, "lead_in_length_m"},
           {p.axial_gain_mps_per_n, "axial_gain_mps_per_n"},
           {p.seat_zone_m, "seat_zone_m"},
           {p.seat_speed_mps, "seat_speed_mps"},
           {p.seat_axial_gain_mps_per_n, "seat_axial_gain_mps_per_n"},
           {p.lateral_gain_mps_per_n, "lateral_gain_mps_per_n"},
           {p.angular_gain_rad_s_per_nm, "angular_gain_rad_s_per_nm"},
           {p.tilt_gain_rad_s_per_nm, "tilt_gain_rad_s_per_nm"},
           {p.lead_in_half_angle_rad, "lead_in_half_angle_rad"},
           {p.follow_force_n, "follow_force_n"},
           {p.follow_torque_nm, "follow_torque_nm"},
           {p.tilt_follow_gain_rad_s_per_nm, "tilt_follow_gain_rad_s_per_nm"},
           {p.max_lateral_speed_mps, "max_lateral_speed_mps"},
           {p.max_angular_speed_rad_s, "max_angular_speed_rad_s"},
           {p.seat_force_tolerance_n, "seat_force_tolerance_n"},
           {p.seat_dwell_s, "seat_dwell_s"},
           {p.blocked_dwell_s, "blocked_dwell_s"},
           {p.side_load_n, "side_load_n"},
           {p.no_progress_s, "no_progress_s"},
           {p.min_progress_m, "min_progress_m"},
           {p.timeout_s, "timeout_s"},
           {p.backoff_m, "backoff_m"},
           {p.backoff_speed_mps, "backoff_speed_mps"},
           {p.max_wrench_age_s, "max_wrench_age_s"},
           {p.max_acceleration_mps2, "max_acceleration_mps2"},
           {p.max_angular_acceleration_rad_s2,
            "max_angular_acceleration_rad_s2"},
       }) {
    if (absl::Status s = Positive(v, name); !s.ok()) return s;
  }
  if (!(p.wrench_filter_s >= 0) || !(p.guide_radius_m >= 0)) {
    return absl::InvalidArgumentError(
        "wrench_filter_s and guide_radius_m must be >= 0");
  }
  if (p.release_fraction >= 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "release_fraction: ", p.release_fraction, " must be below 1"));
  }
  if (p.insertion_force_n >= p.abort_force_n ||
      p.force_threshold_n >= p.abort_force_n) {
    return absl::InvalidArgumentError(absl::StrCat(
        "abort_force_n: ", p.abort_force_n,
        " N must exceed insertion_force_n (", p.insertion_force_n,
        " N) and force_threshold_n (", p.force_threshold_n, " N)"));
  }
  if (p.torque_threshold_nm >= p.abort_torque_nm) {
    return absl::InvalidArgumentError(absl::StrCat(
        "abort_torque_nm: ", p.abort_torque_nm,
        " N·m must exceed torque_threshold_nm (", p.torque_threshold_nm,
        " N·m)"));
  }
  if (p.max_stroke_m != 0 &&
      !(p.max_stroke_m > p.seat_depth_m + p.seat_depth_tolerance_m)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "max_stroke_m: ", p.max_stroke_m,
        " m must exceed seat_depth_m + seat_depth_tolerance_m (",
        p.seat_depth_m + p.seat_depth_tolerance_m, " m), or be 0"));
  }
  if (!(p.payload.mass_kg >= 0) || !p.payload.p_sensor_com.allFinite() ||
      !p.payload.bias.force.allFinite() ||
      !p.payload.bias.torque.allFinite()) {
    return absl::InvalidArgumentError(
        "payload: mass must be >= 0 and every value finite");
  }
  if (absl::Status s = CheckReadyForCommand(cell, snapshot); !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckToolForCommand(snapshot); !s.ok()) return s;
  absl::StatusOr<kinematics::Kr210Kinematics> kin =
      kinematics::Kr210Kinematics::Create(cell.kinematics);
  if (!kin.ok()) return kin.status();
  absl::StatusOr<Eigen::Isometry3d> X =
      kin->Forward(snapshot.commanded, cell.X_flange_tool);
  if (!X.ok()) return X.status();
  return std::make_unique<InsertLaw>(p, snapshot.commanded, *X);
}

}  // namespace visforce::motion
