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
    if (p_.guide_pins_tool.size() == 2) {
      const Eigen::Vector2d a = p_.guide_pins_tool[0].head<2>();
      const Eigen::Vector2d b = p_.guide_pins_tool[1].head<2>();
      pins_ = true;
      pin_mid_ = 0.5 * (a + b);
      pin_half_span_ = 0.5 * (b - a).norm();
      pin_axis_ = (b - a).normalized();
      pin_normal_ = Eigen::Vector2d(-pin_axis_.y(), pin_axis_.x());
    }
  }

  MotionKind kind() const override { return MotionKind::kInsert; }
  const Joints& start_joints() const override { return start_; }
  bool cartesian() const override { return true; }
  MotionPhase phase() const override { return phase_; }

  LawStep Step(const CycleState& s) override;

 private:
  // The retraction's twist: back along -z, complying across it to the
  // side load and torque (the holes may still be on the shanks, wedged at
  // an angle to them: pulled straight out along the tool axis they dragged
  // the pins at 260 N on the twin).
  void BackOff(const Eigen::Vector3d& F, const Eigen::Vector3d& T,
               Eigen::Vector3d* v, Eigen::Vector3d* omega) const {
    *v = ClampNorm(Eigen::Vector3d(2 * p_.lateral_gain_mps_per_n * F.x(),
                                   2 * p_.lateral_gain_mps_per_n * F.y(), 0),
                   p_.max_lateral_speed_mps);
    v->z() = -p_.backoff_speed_mps;
    *omega = ClampNorm(
        Eigen::Vector3d(p_.cone_tilt_gain_rad_s_per_nm * T.x(),
                        p_.cone_tilt_gain_rad_s_per_nm * T.y(),
                        p_.angular_gain_rad_s_per_nm * T.z()),
        p_.max_angular_speed_rad_s);
  }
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
  // Releasing the load the insertion started with (above the abort limits).
  bool releasing_ = false;
  double release_force_n_ = 0;
  double release_torque_nm_ = 0;
  double release_s_ = 0;  // time since the release began
  static constexpr double kReleaseGraceS = 0.03;
  bool filter_started_ = false;
  double stale_s_ = 0;  // time the wrench has been stale (held meanwhile)
  bool passed_lead_in_ = false;  // the holes are on the shanks
  bool touched_ = false;         // the pins felt (at the start, normally)
  double touch_depth_ = 0;       // the depth where first felt
  double quiet_s_ = 0;           // time without a side load or tilt torque
  Eigen::Vector3d F_ = Eigen::Vector3d::Zero();  // filtered contact wrench
  Eigen::Vector3d T_ = Eigen::Vector3d::Zero();
  double seated_s_ = 0;
  // The face's bearing (seat zone): the direction from the tool axis of the
  // first off-centre centre of pressure since the push came on, and whether
  // the pressure has since come back along it to near the axis: the far
  // side bears too, so the face lies flat on the mount (a stiff flat face's
  // pressure jumps between its corners; on one corner it stays out there).
  bool have_bearing_ = false;
  Eigen::Vector2d bearing_dir_ = Eigen::Vector2d::Zero();
  bool flat_ = false;
  bool wedged_ = false;  // a hole wedged on its shank (slow axis)
  // The wrench filtered at kBearingFilterS for the bearing.
  static constexpr double kBearingFilterS = 0.1;
  static constexpr double kFlatCrossM = 0.05;
  static constexpr double kFlatReleaseS = 1.0;
  double off_centre_s_ = 0;  // time a flat face's push has stayed off-centre
  Eigen::Vector3d T_slow_ = Eigen::Vector3d::Zero();
  double push_slow_ = 0;
  double seat_from_depth_ = 0;  // depth when the seated dwell began
  double blocked_s_ = 0;
  double progress_depth_ = 0;  // depth at the last progress mark
  double progress_s_ = 0;      // time since it
  // The guide pins (InsertParams::guide_pins_tool) across z: midpoint,
  // half their distance, the unit vector from the first to the second and
  // z x that.
  bool pins_ = false;
  Eigen::Vector2d pin_mid_ = Eigen::Vector2d::Zero();
  double pin_half_span_ = 0;
  Eigen::Vector2d pin_axis_ = Eigen::Vector2d::UnitX();
  Eigen::Vector2d pin_normal_ = Eigen::Vector2d::UnitY();
  // Each pin's side load from the wrench (pins_ only). The part along the
  // line through the pins is shared: only their sum is seen.
  void PinLoads(const Eigen::Vector3d& F, const Eigen::Vector3d& T,
                Eigen::Vector2d f[2]) const {
    const double t_mid =
        T.z() - (pin_mid_.x() * F.y() - pin_mid_.y() * F.x());
    const double f_line = F.x() * pin_axis_.x() + F.y() * pin_axis_.y();
    const double f_across = F.x() * pin_normal_.x() + F.y() * pin_normal_.y();
    f[0] = 0.5 * f_line * pin_axis_ +
           0.5 * (f_across - t_mid / pin_half_span_) * pin_normal_;
    f[1] = 0.5 * f_line * pin_axis_ +
           0.5 * (f_across + t_mid / pin_half_span_) * pin_normal_;
  }
  Eigen::Vector3d v_prev_ = Eigen::Vector3d::Zero();  // last commanded twist
  Eigen::Vector3d omega_prev_ = Eigen::Vector3d::Zero();
};

LawStep InsertLaw::Step(const CycleState& s) {
  LawStep out;
  out.setpoint = s.commanded;
  const double dt = s.cycle_s;
  time_s_ += dt;

  // The wrench: present and fresh, or stop where we are: hold the setpoint
  // (the robot stands still, nothing moves on an old wrench) and fail once
  // it has been stale for longer than max_wrench_gap_s.
  const std::optional<WrenchInput>& w = s.inputs->wrench;
  if (!w.has_value() || !(w->age_s <= p_.max_wrench_age_s)) {
    stale_s_ += dt;
    if (w.has_value() && stale_s_ <= p_.max_wrench_gap_s) {
      v_prev_.setZero();  // stood still: the acceleration bound on resuming
      omega_prev_.setZero();
      return out;
    }
    out.result = MoveResult::kFailed;
    out.stop = StopDetail{StopReason::kWrenchStale,
                          w.has_value() ? w->age_s
                                        : std::numeric_limits<double>::infinity(),
                          p_.max_wrench_age_s, -1, s.ipoc};
    return out;
  }
  stale_s_ = 0;
  const geometry::Wrench c = ContactWrenchInTool(
      *s.kinematics, *s.cell, p_.payload, s.commanded, w->F_sensor);
  // First-order low-pass (the first sample initialises it).
  const double alpha =
      p_.wrench_filter_s > 0 ? dt / (p_.wrench_filter_s + dt) : 1.0;
  const double beta = dt / (kBearingFilterS + dt);
  const bool first_sample = !filter_started_;
  if (first_sample) {
    F_ = c.force;
    T_ = c.torque;
    T_slow_ = T_;
    push_slow_ = -F_.z();
    filter_started_ = true;
  } else {
    F_ += alpha * (c.force - F_);
    T_ += alpha * (c.torque - T_);
    T_slow_ += beta * (T_ - T_slow_);
    push_slow_ += beta * (-F_.z() - push_slow_);
  }
  // The centre of pressure on the slow filter (zero under pivot_min_push_n):
  // an impact or a face rocking between its corners swings the fast one
  // across the face for a moment.
  const Eigen::Vector2d cop_slow =
      push_slow_ > p_.pivot_min_push_n
          ? Eigen::Vector2d(T_slow_.y() / push_slow_, -T_slow_.x() / push_slow_)
          : Eigen::Vector2d::Zero();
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
  // Starting above the response thresholds: the approach's stop left the
  // pins loaded (its contact switch trips at 30 N, but a stiff contact
  // keeps rising over the loop's delay and the servo's lag; on the
  // real-time twin a pin's cone held 14 N·m, and a start at 6.6 N·m rose to
  // 9.0 N·m over the first 12 ms). Release first, backing off as the
  // back-off does (complying across z), until both fall under the response
  // thresholds; failing only if the load grows past 1.25 times the abort
  // limits and 1.2 times where it started, or the release takes more than
  // backoff_m. For its first kReleaseGraceS the load may still rise on the
  // loop's delay and the servo's lag before the back-off takes hold: up to
  // 1.5 times both then (the demo's release on the real-time twin read
  // 8.64 N·m, 10.33 and 11.16 N·m over the next 8 ms, under 8.9 N·m at
  // 16 ms and 1 N·m at 44 ms; the 1.2 times it started failed it at 8 ms).
  if (first_sample &&
      (F.norm() > p_.force_threshold_n || torque > p_.torque_threshold_nm)) {
    releasing_ = true;
    release_force_n_ = F.norm();
    release_torque_nm_ = torque;
  }
  if (releasing_ && phase_ != MotionPhase::kBackingOff) {
    const bool grace = release_s_ < kReleaseGraceS;
    release_s_ += dt;
    const auto growth_limit = [grace](double abort, double start) {
      return grace ? 1.5 * std::max(abort, start)
                   : std::max(1.25 * abort, 1.2 * start);
    };
    const double force_limit =
        growth_limit(p_.abort_force_n, release_force_n_);
    const double torque_limit =
        growth_limit(p_.abort_torque_nm, release_torque_nm_);
    if (F.norm() < p_.force_threshold_n && torque < p_.torque_threshold_nm) {
      releasing_ = false;  // released: this cycle already inserts
    } else if (F.norm() > force_limit) {
      Abort({StopReason::kForceLimit, F.norm(), force_limit, -1, s.ipoc});
    } else if (torque > torque_limit) {
      Abort({StopReason::kTorqueLimit, torque, torque_limit, -1, s.ipoc});
    } else if (-depth_ > p_.backoff_m) {
      Abort(F.norm() / p_.abort_force_n > torque / p_.abort_torque_nm
                ? StopDetail{StopReason::kForceLimit, F.norm(),
                             p_.abort_force_n, -1, s.ipoc}
                : StopDetail{StopReason::kTorqueLimit, torque,
                             p_.abort_torque_nm, -1, s.ipoc});
    }
  }
  if (phase_ == MotionPhase::kBackingOff || releasing_) {
    BackOff(F, T, &v, &omega);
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
      BackOff(F, T, &v, &omega);
    } else {
      // Axial admittance towards the push force.
      const double earliest_seat = p_.seat_depth_m - p_.seat_depth_tolerance_m;
      const bool deep_enough = depth_ >= earliest_seat;
      const bool seat_zone = depth_ >= earliest_seat - p_.seat_zone_m;
      const double gain =
          seat_zone ? p_.seat_axial_gain_mps_per_n : p_.axial_gain_mps_per_n;
      const double tilt = std::hypot(T.x(), T.y());
      const bool touching =
          side > p_.follow_force_n || tilt > p_.follow_torque_nm ||
          push > p_.follow_force_n;
      quiet_s_ = touching ? 0 : quiet_s_ + dt;
      if (touching && !touched_) {
        touched_ = true;
        touch_depth_ = depth_;
      }
      // Latched: once past, brushes against the shanks do not slow it. The
      // lead-in counts from the first touch (at the start, after an
      // approach's contact): an insertion started short of the pins meets
      // them at the cone speed, not the shank's.
      passed_lead_in_ =
          passed_lead_in_ ||
          (touched_ && depth_ - touch_depth_ >= p_.lead_in_length_m &&
           quiet_s_ >= 0.2);
      // Half the lead-in past the first touch: a tip outside its hole
      // would have stood on the face before this.
      const bool past_half_lead_in =
          touched_ && depth_ - touch_depth_ >= p_.lead_in_length_m / 2;
      // A hole wedged on its shank (half the lead-in past the first touch,
      // short of the seat zone, a push above wedge_push_n without a side
      // load): from then on down to the seat zone at wedge_speed_mps. The
      // wedged hole keeps rubbing as it slides: let go at the shank speed,
      // it wedged again within a cycle.
      if (p_.wedge_push_n > 0 && !seat_zone && past_half_lead_in &&
          side < p_.side_load_n && push > p_.wedge_push_n) {
        wedged_ = true;
      }
      // On the shanks: past the lead-in, or past half of it off the cones.
      // With the pins known, off either cone: one hole already on its
      // shank while the other still rides its cone sticks there as hard
      // as two would, the cone's side load notwithstanding.
      Eigen::Vector2d f[2];
      if (pins_) PinLoads(F, T, f);
      const double least_side =
          pins_ ? std::min(f[0].norm(), f[1].norm()) : side;
      const bool on_shanks =
          passed_lead_in_ ||
          (past_half_lead_in && least_side < p_.follow_force_n);
      // Where the seat depth puts the shanks' tops, less 1 mm (2 sd of the
      // target's depth error): a hole centred on its pin is first felt deep
      // on its cone, and the half lead-in past that touch comes late. The
      // speed only: the cone's tilt gain stays while the side load says
      // a hole may still ride its cone.
      const bool shank_depth =
          p_.shank_length_m > 0 &&
          depth_ >= p_.seat_depth_m - p_.shank_length_m - 1e-3;
      double cap = seat_zone ? p_.seat_speed_mps
                   : wedged_ ? p_.wedge_speed_mps
                   : on_shanks || shank_depth ? p_.shank_speed_mps
                                              : p_.max_speed_mps;
      // The load throttles the advance: at the response thresholds the
      // axis stops, so the compliance across it catches up before a stiff
      // contact can drive the side load or torque past them. Short of half
      // the lead-in past the first touch, the unfiltered load too: there a
      // hole's bore strikes its cone while the other hole rides its own, a
      // twist couple that rose 3.4 N·m in two cycles on the twin while the
      // filtered torque read under a third of it (Monte-Carlo trial 58
      // of 1000: 4.51 N·m; with it 3.54). Past it, the filtered load
      // alone: the shanks' stick-slip would throttle the advance for
      // nothing.
      double load = std::max(side / p_.force_threshold_n,
                             torque / p_.torque_threshold_nm);
      if (!past_half_lead_in) {
        load = std::max({load,
                         std::hypot(c.force.x(), c.force.y()) /
                             p_.force_threshold_n,
                         c.torque.norm() / p_.torque_threshold_nm});
      }
      cap *= std::clamp(1.0 - load, 0.0, 1.0);
      // Before the first push the cap (the admittance's gain is set for
      // the stiff face, not for the approach to it).
      v.z() = push_raw < p_.follow_force_n && push < p_.follow_force_n
                  ? cap
                  : std::clamp(gain * (p_.insertion_force_n - push_raw),
                               -p_.backoff_speed_mps, cap);
      // Compliance across z: an admittance driving the lateral force and
      // the torque to zero. With the z gain lateral / r^2 (r the pins'
      // distance from the tool axis) each of two pins on opposite sides
      // moves along its own side load, independently of the other.
      if (side > p_.force_threshold_n || torque > p_.torque_threshold_nm) {
        complying_ = true;
      } else if (side < p_.release_fraction * p_.force_threshold_n &&
                 torque < p_.release_fraction * p_.torque_threshold_nm) {
        complying_ = false;
      }
      const bool comply = complying_ || !p_.hold_below_thresholds;
      if (!seat_zone || push < p_.follow_force_n) {
        have_bearing_ = false;
        flat_ = false;
      } else if (push_slow_ > p_.pivot_min_push_n && side < push) {
        const Eigen::Vector2d& cop = cop_slow;
        // The first bearing is off-centre (a corner or an edge); the face
        // lies flat once the push has come back along it to within
        // kFlatCrossM of the axis or beyond: the far side bears too (on one
        // corner or edge it stays out there). Not short of the earliest
        // seat: there the face cannot lie flat, and the push swinging
        // through the middle is the holes wedging on the shanks (below).
        if (!have_bearing_ && cop.norm() >= p_.min_pivot_radius_m) {
          bearing_dir_ = cop.normalized();
          have_bearing_ = true;
        } else if (have_bearing_ && cop.dot(bearing_dir_) < kFlatCrossM &&
                   deep_enough) {
          flat_ = true;
        }
        // A face found flat whose push then stays out on one corner (for
        // kFlatReleaseS on the slow filter; a rocking face's comes back
        // within a fraction of that) is not flat: the swing through the
        // middle was the holes coming off a wedge. Bear on that corner.
        off_centre_s_ = flat_ && cop.norm() >= p_.min_pivot_radius_m
                            ? off_centre_s_ + dt
                            : 0;
        if (off_centre_s_ >= kFlatReleaseS) {
          flat_ = false;
          bearing_dir_ = cop.normalized();
          off_centre_s_ = 0;
        }
      }
      if (comply && !flat_) {
        // A side load above half the push is a hole riding a cone, whose
        // axial stiffness is the contact's times sin^2 of its half-angle
        // (the lateral axes comply): the tilt may close fast there. A push
        // without a side load is the face: stiff, the low gain. So is a
        // hole on its shank: a bore wedged there is as stiff as the face,
        // and a fast tilt drives it along its pin (on the twin a shank's
        // stick-slip swung the filtered push under twice the side load,
        // and the cone's gain turned 0.7 mrad/s, 0.2 mm/s at the pins).
        const double tilt_gain = side > 0.5 * push && !on_shanks
                                     ? p_.cone_tilt_gain_rad_s_per_nm
                                     : p_.tilt_gain_rad_s_per_nm;
        omega.x() = tilt_gain * T.x();
        omega.y() = tilt_gain * T.y();
      }
      if (comply && !pins_) {
        v.x() = p_.lateral_gain_mps_per_n * F.x();
        v.y() = p_.lateral_gain_mps_per_n * F.y();
        omega.z() = p_.angular_gain_rad_s_per_nm * T.z();
      }
      if (pins_) {
        // Each pin's side load, its hole moved along it, and the motions
        // of the two holes fitted by one rigid motion of the face.
        Eigen::Vector2d u[2];
        const double gain = comply ? 2 * p_.lateral_gain_mps_per_n : 0.0;
        const double lead = p_.follow_lead * std::max(v.z(), 0.0) *
                            std::tan(p_.lead_in_half_angle_rad);
        for (int i = 0; i < 2; ++i) {
          u[i] = gain * f[i];
          const double n = f[i].norm();
          if (!seat_zone && n > p_.follow_force_n) u[i] += lead * f[i] / n;
        }
        const Eigen::Vector2d v_mid = 0.5 * (u[0] + u[1]);
        const double w_z =
            (u[1] - u[0]).dot(pin_normal_) / (2 * pin_half_span_);
        v.x() = v_mid.x() + w_z * pin_mid_.y();
        v.y() = v_mid.y() - w_z * pin_mid_.x();
        omega.z() = w_z;
      }
      // A push carried by one point of the face (a corner or one pin, the
      // face tilted against the mount): turn about that point, so that the
      // rest of the face comes down while the point keeps its load. The
      // point follows from the wrench: T_xy = p x F_z for a force on the
      // face plane.
      bool pivoting = false;
      if (p_.pivot_gain_rad_s_per_nm > 0 && push > p_.pivot_min_push_n &&
          side < push && !flat_) {
        const Eigen::Vector3d c(T.y() / push, -T.x() / push, 0);
        // Near the middle it is the face pressed flat (its pressure's
        // centre is anywhere in the middle): nothing to turn about. And
        // the point must hold over the slow filter too: a face rocking
        // between its corners has one there only for a moment.
        if (c.norm() >= p_.min_pivot_radius_m &&
            c.norm() <= p_.max_pivot_radius_m &&
            cop_slow.norm() >= p_.min_pivot_radius_m &&
            cop_slow.dot(c.head<2>()) > 0.7 * cop_slow.norm() * c.norm()) {
          // The far side, up to |c| + max_pivot_radius from the point,
          // comes down no faster than the seat speed, as the face meets
          // the mount there next.
          const Eigen::Vector3d w = ClampNorm(
              Eigen::Vector3d(p_.pivot_gain_rad_s_per_nm * T.x(),
                              p_.pivot_gain_rad_s_per_nm * T.y(), 0),
              p_.seat_speed_mps / (c.norm() + p_.max_pivot_radius_m));
          omega += w;
          v -= w.cross(c);
          pivoting = true;
        }
      }
      // Jammed on the shanks: the holes tilted to the pins about the line
      // through them (the cones' contacts lie on that line, so nothing
      // turned the face about it before), each bore touching its pin at
      // the workpiece face and at the shank's top. Friction there holds the
      // push, with a small restoring couple about the tilt axis (push x L /
      // 2 mu: 0.2 N·m for a 9 N push, L = 9 mm, on the twin). Short of the
      // earliest seat the face cannot lie flat on the mount, so a push this
      // central is that wedge: turn along the couple at jam_gain. Each turn
      // frees the holes to slide on until they wedge again, deeper, at a
      // smaller tilt (clearance / L). Within the seat depth's tolerance it
      // may be either (holes wedged 2 mm short passed for seated): turn
      // there too, slowly, unless the face was found flat.
      const bool jam = p_.jam_gain_rad_s_per_nm > 0 && pins_ &&
                       past_half_lead_in && !flat_ &&
                       push > p_.follow_force_n && side < p_.side_load_n &&
                       tilt <= push * p_.jam_cop_radius_m;
      if (jam) {
        // Within the seat depth's tolerance the face may be on the mount,
        // ~7.7e5 N·m/rad stiff on the twin: turn slowly there.
        const double rate =
            deep_enough ? p_.jam_seat_rate_rad_s : p_.jam_max_rate_rad_s;
        // About the line through the pins only: that keeps the holes'
        // mouths where they are, while a turn across it would slide the
        // holes along their pins, which the wedge's friction holds.
        const double t_line = T.x() * pin_axis_.x() + T.y() * pin_axis_.y();
        const double w =
            std::clamp(p_.jam_gain_rad_s_per_nm * t_line, -rate, rate);
        omega.x() = w * pin_axis_.x();
        omega.y() = w * pin_axis_.y();
      }
      // Riding a lead-in: slide along the cone (its tangent, from the side
      // load's direction and the cone's half-angle) at the axial speed.
      if (!pins_ && p_.follow_lead > 0 && side > p_.follow_force_n &&
          !seat_zone) {
        const double vl =
            p_.follow_lead * std::max(v.z(), 0.0) *
            std::tan(p_.lead_in_half_angle_rad);
        v.x() += vl * F.x() / side;
        v.y() += vl * F.y() / side;
      }
      {
        const Eigen::Vector3d vxy = ClampNorm(Eigen::Vector3d(v.x(), v.y(), 0),
                                              p_.max_lateral_speed_mps);
        v.x() = vxy.x();
        v.y() = vxy.y();
        omega = ClampNorm(omega, p_.max_angular_speed_rad_s);
      }
      // Seated, blocked, stuck.
      // On the slow filter: a face pressed flat on a stiff mount rocks
      // between its corners at a few hertz.
      const bool at_push = std::abs(push_slow_ - p_.insertion_force_n) <=
                           p_.seat_force_tolerance_n;
      // The push spread over the face: its centre of pressure (filtered at
      // 0.1 s) within seat_cop_radius_m of the tool axis, not on a corner
      // or one pin. A face found flat (flat_, above) must show it too:
      // holes jammed on the shanks 4.7 mm short of the mount, inside the
      // seat depth's tolerance, passed for seated on the flat_ latch alone
      // (their push 0.27 m off the axis, the face 0.66 deg off the mount).
      const bool spread = std::hypot(T_slow_.x(), T_slow_.y()) <=
                          push_slow_ * p_.seat_cop_radius_m;
      // And no progress: the setpoint has not moved on by more than
      // seat_progress_m since the dwell began, and the face is not turning
      // about a corner (its far side comes down at the seat speed, while
      // the axis moves on by only the corner's share of that: 8 um in the
      // dwell at 0.12 mm/s with the corner 0.27 m out, and on the
      // real-time twin faces on one corner, 0.3 mm up at the far pin,
      // passed for seated).
      if (!(at_push && deep_enough && spread) || pivoting ||
          depth_ - seat_from_depth_ > p_.seat_progress_m) {
        seated_s_ = 0;
        seat_from_depth_ = depth_;
      } else {
        seated_s_ += dt;
      }
      // Blocked within half the lead-in's length of where the pins were
      // first felt (a tip outside its hole stands on the face there, at
      // once): deeper, the push is a hole wedged on its pin (one hole
      // tilted 1.1 deg to its pin wedged 10 mm in and passed for beyond
      // capture when this was the whole lead-in) or the face met early,
      // which the jam turn and the pivot take on.
      const bool blocked = push >= p_.insertion_force_n -
                                       p_.seat_force_tolerance_n &&
                           !deep_enough && side < p_.side_load_n &&
                           !past_half_lead_in;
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
        BackOff(F, T, &v, &omega);
      } else if (!deep_enough && progress_s_ >= p_.no_progress_s) {
        // Stuck before the holes took the pins' cones (the start is at
        // contact height): a tip outside its lead-in, whatever the side
        // load; deeper, jammed.
        Abort({!past_half_lead_in ? StopReason::kBeyondCapture
                                  : StopReason::kNoProgress,
               depth_, earliest_seat, -1, s.ipoc});
        BackOff(F, T, &v, &omega);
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


}  // namespace

absl::Status CheckInsertParams(const InsertParams& p) {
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
           {p.seat_cop_radius_m, "seat_cop_radius_m"},
           {p.seat_progress_m, "seat_progress_m"},
           {p.min_pivot_radius_m, "min_pivot_radius_m"},
           {p.cone_tilt_gain_rad_s_per_nm, "cone_tilt_gain_rad_s_per_nm"},
           {p.max_pivot_radius_m, "max_pivot_radius_m"},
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
           {p.jam_cop_radius_m, "jam_cop_radius_m"},
           {p.jam_max_rate_rad_s, "jam_max_rate_rad_s"},
           {p.jam_seat_rate_rad_s, "jam_seat_rate_rad_s"},
           {p.wedge_speed_mps, "wedge_speed_mps"},
           {p.max_wrench_gap_s, "max_wrench_gap_s"},
           {p.max_acceleration_mps2, "max_acceleration_mps2"},
           {p.max_angular_acceleration_rad_s2,
            "max_angular_acceleration_rad_s2"},
       }) {
    if (absl::Status s = CheckPositive(v, name); !s.ok()) return s;
  }
  if (!(p.wrench_filter_s >= 0) || !(p.pivot_gain_rad_s_per_nm >= 0) ||
      !(p.pivot_min_push_n >= 0) || !(p.follow_lead >= 0) ||
      !(p.jam_gain_rad_s_per_nm >= 0) || !(p.wedge_push_n >= 0) ||
      !(p.shank_length_m >= 0)) {
    return absl::InvalidArgumentError(
        "wrench_filter_s, pivot_gain_rad_s_per_nm, pivot_min_push_n, "
        "follow_lead, jam_gain_rad_s_per_nm, wedge_push_n and shank_length_m "
        "must be >= 0");
  }
  if (p.release_fraction >= 1) {
    return absl::InvalidArgumentError(absl::StrCat(
        "release_fraction: ", p.release_fraction, " must be below 1"));
  }
  if (!p.guide_pins_tool.empty()) {
    if (p.guide_pins_tool.size() != 2 || !p.guide_pins_tool[0].allFinite() ||
        !p.guide_pins_tool[1].allFinite() ||
        (p.guide_pins_tool[1] - p.guide_pins_tool[0]).head<2>().norm() <
            0.01) {
      return absl::InvalidArgumentError(
          "guide_pins_tool: give none or two finite pin positions at least "
          "10 mm apart across the tool z axis");
    }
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
  if (!(p.lead_in_half_angle_rad < M_PI / 2)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "lead_in_half_angle_rad: ", p.lead_in_half_angle_rad,
        " rad; a cone's half-angle must be below pi/2 (the paper's pins: "
        "0.2915, atan(3/10))"));
  }
  return CheckPayloadFinite(p.payload);
}

absl::StatusOr<std::unique_ptr<MotionLaw>> PrepareInsert(
    const CellModel& cell, const ControlSnapshot& snapshot,
    const InsertParams& p) {
  if (absl::Status s = CheckInsertParams(p); !s.ok()) return s;
  absl::StatusOr<CartesianStart> start = PrepareCartesianStart(cell, snapshot);
  if (!start.ok()) return start.status();
  return std::make_unique<InsertLaw>(p, snapshot.commanded,
                                     start->X_base_tool);
}

}  // namespace visforce::motion
