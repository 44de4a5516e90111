#include "sim/physics/cell_physics.h"

#include <mujoco/mujoco.h>

#include <algorithm>
#include <cmath>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "libs/geometry/proto_conversions.h"
#include "sim/scenario_loader.h"

namespace visforce::sim {

struct CellPhysics::MjState {
  mjModel* m = nullptr;
  mjData* d = nullptr;
  int sensor_body = -1;
  int workpiece_body = -1;
  int target_body = -1;
  int target_qpos_adr = -1;
  int target_qvel_adr = -1;
  int qpos_adr = -1;
  int force_adr = -1;
  int torque_adr = -1;
  ~MjState() {
    if (d != nullptr) mj_deleteData(d);
    if (m != nullptr) mj_deleteModel(m);
  }
};

namespace {

constexpr char kModelFile[] = "visforce_cell.xml";

// Compiles MJCF text through MuJoCo's virtual file system (no temp file).
absl::StatusOr<mjModel*> CompileXml(const std::string& xml) {
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  if (mj_makeEmptyFileVFS(vfs.get(), kModelFile,
                          static_cast<int>(xml.size())) != 0) {
    return absl::InternalError("MuJoCo VFS: cannot create the model file");
  }
  const int idx = mj_findFileVFS(vfs.get(), kModelFile);
  std::memcpy(vfs->filedata[idx], xml.data(), xml.size());
  char error[1024] = {0};
  mjModel* m = mj_loadXML(kModelFile, vfs.get(), error, sizeof(error));
  mj_deleteVFS(vfs.get());
  if (m == nullptr) {
    return absl::InternalError(
        absl::StrCat("MuJoCo rejected the generated model: ", error));
  }
  return m;
}

Eigen::Isometry3d MakePose(const mjtNum* pos, const mjtNum* quat) {
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = Eigen::Quaterniond(quat[0], quat[1], quat[2], quat[3])
                   .normalized()
                   .toRotationMatrix();
  X.translation() = Eigen::Vector3d(pos[0], pos[1], pos[2]);
  return X;
}

// Holes given in a part's frame (z = hole axis) placed by X_world_part.
std::vector<HoleTruth> HolesInWorld(
    const google::protobuf::RepeatedPtrField<Hole>& holes,
    const Eigen::Isometry3d& X_world_part) {
  std::vector<HoleTruth> out;
  for (const Hole& h : holes) {
    HoleTruth t;
    t.name = h.name();
    t.p_world = X_world_part * Eigen::Vector3d(h.position().x(),
                                               h.position().y(),
                                               h.position().z());
    t.axis_world = X_world_part.linear().col(2);
    t.diameter_m = h.diameter_m();
    out.push_back(t);
  }
  return out;
}

}  // namespace

CellPhysics::~CellPhysics() = default;

absl::StatusOr<std::unique_ptr<CellPhysics>> CellPhysics::Create(
    const Scenario& scenario, const PhysicsOptions& options) {
  if (auto s = ValidateScenario(scenario); !s.ok()) return s;
  auto frames = GetFrames(scenario);
  if (!frames.ok()) return frames.status();
  auto q0 = geometry::FromProto(scenario.robot().initial_joints(),
                                "robot.initial_joints");
  if (!q0.ok()) return q0.status();

  auto errors = DrawTwinErrors(scenario);
  if (!errors.ok()) return errors.status();

  std::unique_ptr<CellPhysics> p(new CellPhysics());
  p->scenario_ = scenario;
  p->errors_ = *std::move(errors);
  p->frames_ = *frames;
  p->frames_.X_tool_workpiece = p->errors_.X_tool_workpiece;
  const Eigen::Isometry3d X_world_sensor0 =
      p->ServoTargetPose(*q0, p->travel_);
  auto model = BuildModelXml(scenario, p->frames_, X_world_sensor0,
                             scenario.physics_step_s(), options);
  if (!model.ok()) return model.status();
  p->xml_ = std::move(model->xml);
  p->info_ = std::move(model->info);

  auto m = CompileXml(p->xml_);
  if (!m.ok()) return m.status();
  p->mj_ = std::make_unique<MjState>();
  MjState& mj = *p->mj_;
  mj.m = *m;
  mj.d = mj_makeData(mj.m);
  if (mj.d == nullptr) return absl::InternalError("MuJoCo: mj_makeData failed");
  mj.sensor_body = mj_name2id(mj.m, mjOBJ_BODY, kSensorBody);
  mj.workpiece_body = mj_name2id(mj.m, mjOBJ_BODY, kWorkpieceBody);
  const int target = mj_name2id(mj.m, mjOBJ_BODY, kServoTargetBody);
  const int force = mj_name2id(mj.m, mjOBJ_SENSOR, kForceSensor);
  const int torque = mj_name2id(mj.m, mjOBJ_SENSOR, kTorqueSensor);
  if (mj.sensor_body < 0 || mj.workpiece_body < 0 || target < 0 || force < 0 ||
      torque < 0) {
    return absl::InternalError("MuJoCo model lacks a named element");
  }
  mj.target_body = target;
  mj.target_qpos_adr = mj.m->jnt_qposadr[mj.m->body_jntadr[target]];
  mj.target_qvel_adr = mj.m->jnt_dofadr[mj.m->body_jntadr[target]];
  // Cancel the target's weight (applied force in world, at its centre).
  const double mt = mj.m->body_mass[target];
  for (int i = 0; i < 3; ++i) {
    mj.d->xfrc_applied[6 * target + i] = -mt * mj.m->opt.gravity[i];
  }
  mj.qpos_adr = mj.m->jnt_qposadr[mj.m->body_jntadr[mj.sensor_body]];
  mj.force_adr = mj.m->sensor_adr[force];
  mj.torque_adr = mj.m->sensor_adr[torque];

  p->q_now_ = p->q_from_ = p->q_to_ = p->q_ramp_ = *q0;
  p->arm_.fill(*q0);
  p->ApplyServoTarget(*q0, *q0);
  mj_forward(mj.m, mj.d);
  p->sensor_window_.resize(static_cast<size_t>(std::max(
      1L, std::lround(options.sensor_average_s / scenario.physics_step_s()))));
  for (size_t i = 0; i < p->sensor_window_.size(); ++i) p->RecordSensor();
  // Let the payload settle on the servo, then start the clock.
  const long settle = std::lround(kSettleS / scenario.physics_step_s());
  for (long i = 0; i < settle; ++i) p->Step();
  mj.d->time = 0;
  p->step_target_s_ = 0;
  return p;
}

double CellPhysics::time_s() const { return mj_->d->time; }
double CellPhysics::step_s() const { return mj_->m->opt.timestep; }

absl::Status CellPhysics::SetJoints(const geometry::Joints& q, double ramp_s) {
  for (int i = 0; i < 6; ++i) {
    if (!std::isfinite(q[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("SetJoints: A", i + 1, " is not finite"));
    }
  }
  if (!(ramp_s >= 0) || !std::isfinite(ramp_s)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("SetJoints: ramp_s must be >= 0 (got %g)", ramp_s));
  }
  q_from_ = q_ramp_;
  q_to_ = q;
  ramp_steps_ = std::lround(ramp_s / step_s());
  ramp_done_ = 0;
  if (ramp_steps_ == 0) arm_.fill(q);  // a jump is not smoothed
  return absl::OkStatus();
}

absl::Status CellPhysics::SetArmSmoothing(double hz) {
  if (!(hz >= 0) || !std::isfinite(hz)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "SetArmSmoothing: hz must be finite and >= 0 (got %g)", hz));
  }
  arm_alpha_ = hz > 0 ? 1 - std::exp(-2 * M_PI * hz * step_s()) : 0;
  arm_.fill(q_now_);
  return absl::OkStatus();
}

Eigen::Isometry3d CellPhysics::ServoTargetPose(
    const geometry::Joints& q, const geometry::Joints& travel) const {
  return frames_.X_world_base * errors_.robot.X_base_flange(q, travel) *
         frames_.X_flange_sensor;
}

void CellPhysics::ApplyServoTarget(const geometry::Joints& q_at,
                                   const geometry::Joints& q_next) {
  MjState& mj = *mj_;
  const double dt = step_s();
  geometry::Joints travel_next = travel_;
  for (int i = 0; i < 6; ++i) travel_next[i] += std::abs(q_next[i] - q_at[i]);
  const Eigen::Isometry3d X_at = ServoTargetPose(q_at, travel_);
  // The commanded twist over this step (finite difference of the FK).
  const Eigen::Isometry3d X_next = ServoTargetPose(q_next, travel_next);
  const Eigen::Vector3d v = (X_next.translation() - X_at.translation()) / dt;
  // A free joint's angular velocity is in the body frame.
  const Eigen::AngleAxisd dR(X_at.linear().transpose() * X_next.linear());
  const Eigen::Vector3d w_local = dR.axis() * dR.angle() / dt;
  const Eigen::Quaterniond q(X_at.linear());
  mjtNum* qpos = mj.d->qpos + mj.target_qpos_adr;
  mjtNum* qvel = mj.d->qvel + mj.target_qvel_adr;
  for (int i = 0; i < 3; ++i) qpos[i] = X_at.translation()[i];
  qpos[3] = q.w();
  qpos[4] = q.x();
  qpos[5] = q.y();
  qpos[6] = q.z();
  for (int i = 0; i < 3; ++i) {
    qvel[i] = v[i];
    qvel[3 + i] = w_local[i];
  }
}

void CellPhysics::Step() {
  const geometry::Joints q_prev = q_now_;
  if (ramp_done_ < ramp_steps_) {
    ++ramp_done_;
    const double s = static_cast<double>(ramp_done_) / ramp_steps_;
    for (int i = 0; i < 6; ++i) {
      q_ramp_[i] = q_from_[i] + s * (q_to_[i] - q_from_[i]);
    }
  } else {
    q_ramp_ = q_to_;
  }
  if (arm_alpha_ > 0) {
    for (int i = 0; i < 6; ++i) {
      arm_[0][i] += arm_alpha_ * (q_ramp_[i] - arm_[0][i]);
      arm_[1][i] += arm_alpha_ * (arm_[0][i] - arm_[1][i]);
      arm_[2][i] += arm_alpha_ * (arm_[1][i] - arm_[2][i]);
    }
    q_now_ = arm_[2];
    // Within a nanoradian of the joints: there (the lags never quite are).
    bool settled = true;
    for (int i = 0; i < 6; ++i) {
      settled = settled && std::abs(q_now_[i] - q_ramp_[i]) < 1e-9 &&
                std::abs(arm_[0][i] - q_ramp_[i]) < 1e-9;
    }
    if (settled) {
      q_now_ = q_ramp_;
      arm_.fill(q_ramp_);
    }
  } else {
    q_now_ = q_ramp_;
  }
  // MuJoCo solves the weld at the state the step starts from, so the target
  // is the commanded pose of that instant with the commanded velocity over
  // the step. A jump (ramp 0) is applied at once, at rest.
  if (ramp_steps_ == 0 || q_now_ == q_prev) {
    ApplyServoTarget(q_now_, q_now_);
  } else {
    ApplyServoTarget(q_prev, q_now_);
  }
  for (int i = 0; i < 6; ++i) travel_[i] += std::abs(q_now_[i] - q_prev[i]);
  mj_step(mj_->m, mj_->d);
  RecordSensor();
}

void CellPhysics::RecordSensor() {
  const mjtNum* s = mj_->d->sensordata;
  // MuJoCo: what the parent (robot side) exerts on the child (load); the
  // sensor reads what the load exerts on it.
  geometry::Wrench& w = sensor_window_[sensor_next_];
  w.force = -Eigen::Vector3d(s[mj_->force_adr], s[mj_->force_adr + 1],
                             s[mj_->force_adr + 2]);
  w.torque = -Eigen::Vector3d(s[mj_->torque_adr], s[mj_->torque_adr + 1],
                              s[mj_->torque_adr + 2]);
  sensor_next_ = (sensor_next_ + 1) % sensor_window_.size();
}

void CellPhysics::StepFor(double seconds) {
  if (!(seconds > 0) || !std::isfinite(seconds)) return;
  const double dt = step_s();
  // Resynchronise if Step() was called on its own since.
  if (step_target_s_ < time_s() - dt) step_target_s_ = time_s();
  step_target_s_ += seconds;
  while (time_s() + 0.5 * dt <= step_target_s_) Step();
}

Eigen::Isometry3d CellPhysics::SensorPoseWorld() const {
  const mjtNum* qpos = mj_->d->qpos + mj_->qpos_adr;
  return MakePose(qpos, qpos + 3);
}

absl::StatusOr<Eigen::Isometry3d> CellPhysics::X_world(
    const std::string& body) const {
  const Eigen::Isometry3d X_world_sensor = SensorPoseWorld();
  const Eigen::Isometry3d X_world_flange =
      X_world_sensor * frames_.X_flange_sensor.inverse();
  const Eigen::Isometry3d X_world_tool = X_world_flange * frames_.X_flange_tool;
  if (body == "sensor") return X_world_sensor;
  if (body == "flange") return X_world_flange;
  if (body == "tool") return X_world_tool;
  if (body == "workpiece") return X_world_tool * frames_.X_tool_workpiece;
  if (body == "ee_body") return X_world_tool * frames_.X_tool_eebody;
  if (body == "probe_body") return X_world_probebody_;
  if (body == "mount") return frames_.X_world_mount;
  if (body == "base") return frames_.X_world_base;
  if (body == "flange_command") {
    return frames_.X_world_base * errors_.robot.X_base_flange(q_now_, travel_);
  }
  return absl::NotFoundError(absl::StrCat("no body \"", body, "\" (known: ",
                                          absl::StrJoin(kBodies, ", "), ")"));
}

geometry::Wrench CellPhysics::F_sensor() const {
  geometry::Wrench w;
  for (const geometry::Wrench& s : sensor_window_) {
    w.force += s.force;
    w.torque += s.torque;
  }
  const double n = static_cast<double>(sensor_window_.size());
  w.force /= n;
  w.torque /= n;
  return w;
}

void CellPhysics::ComputeContactWrenchWorld(
    Eigen::Vector3d* f_world, Eigen::Vector3d* t_world_at_wp) const {
  const mjModel* m = mj_->m;
  mjData* d = mj_->d;
  const Eigen::Vector3d o = (*X_world("workpiece")).translation();
  f_world->setZero();
  t_world_at_wp->setZero();
  for (int i = 0; i < d->ncon; ++i) {
    const mjContact& c = d->contact[i];
    const bool wp1 = m->geom_bodyid[c.geom1] == mj_->workpiece_body;
    const bool wp2 = m->geom_bodyid[c.geom2] == mj_->workpiece_body;
    if (wp1 == wp2) continue;
    mjtNum local[6];
    mj_contactForce(m, d, i, local);
    // The contact frame's rows are its axes in world (normal first, from
    // geom1 to geom2); the force acts on geom2, its opposite on geom1.
    Eigen::Vector3d f = Eigen::Vector3d::Zero(), t = Eigen::Vector3d::Zero();
    for (int r = 0; r < 3; ++r) {
      const Eigen::Vector3d axis(c.frame[3 * r], c.frame[3 * r + 1],
                                 c.frame[3 * r + 2]);
      f += local[r] * axis;
      t += local[3 + r] * axis;
    }
    const double sign = wp2 ? 1.0 : -1.0;
    const Eigen::Vector3d pos(c.pos[0], c.pos[1], c.pos[2]);
    *f_world += sign * f;
    *t_world_at_wp += sign * (t + (pos - o).cross(f));
  }
}

geometry::Wrench CellPhysics::F_contact_world_at_workpiece() const {
  geometry::Wrench w;
  ComputeContactWrenchWorld(&w.force, &w.torque);
  return w;
}

geometry::Wrench CellPhysics::F_contact_tool() const {
  Eigen::Vector3d f, t_wp;
  ComputeContactWrenchWorld(&f, &t_wp);
  const Eigen::Isometry3d X_world_tool = *X_world("tool");
  const Eigen::Vector3d o_wp = (*X_world("workpiece")).translation();
  // Moment about the tool origin: t_tool = t_wp + (o_wp - o_tool) x f.
  const Eigen::Vector3d t_tool =
      t_wp + (o_wp - X_world_tool.translation()).cross(f);
  geometry::Wrench w;
  w.force = X_world_tool.linear().transpose() * f;
  w.torque = X_world_tool.linear().transpose() * t_tool;
  return w;
}

int CellPhysics::contact_count() const {
  const mjModel* m = mj_->m;
  const mjData* d = mj_->d;
  int n = 0;
  for (int i = 0; i < d->ncon; ++i) {
    const bool wp1 = m->geom_bodyid[d->contact[i].geom1] == mj_->workpiece_body;
    const bool wp2 = m->geom_bodyid[d->contact[i].geom2] == mj_->workpiece_body;
    if (wp1 != wp2) ++n;
  }
  return n;
}

bool CellPhysics::BuffersOverflowed() const {
  return mj_->d->warning[mjWARN_CONTACTFULL].number > 0 ||
         mj_->d->warning[mjWARN_CNSTRFULL].number > 0;
}

std::vector<CellPhysics::ContactInfo> CellPhysics::Contacts() const {
  const mjModel* m = mj_->m;
  mjData* d = mj_->d;
  std::vector<ContactInfo> out;
  for (int i = 0; i < d->ncon; ++i) {
    const mjContact& c = d->contact[i];
    const bool wp1 = m->geom_bodyid[c.geom1] == mj_->workpiece_body;
    const bool wp2 = m->geom_bodyid[c.geom2] == mj_->workpiece_body;
    if (wp1 == wp2) continue;
    const double sign = wp2 ? 1.0 : -1.0;
    mjtNum local[6];
    mj_contactForce(m, d, i, local);
    ContactInfo info;
    const int mine = wp2 ? c.geom2 : c.geom1;
    const int other = wp2 ? c.geom1 : c.geom2;
    const char* a = mj_id2name(m, mjOBJ_GEOM, mine);
    const char* b = mj_id2name(m, mjOBJ_GEOM, other);
    info.workpiece_geom = a != nullptr ? a : "";
    info.other_geom = b != nullptr ? b : "";
    info.p_world = Eigen::Vector3d(c.pos[0], c.pos[1], c.pos[2]);
    info.normal_world =
        sign * Eigen::Vector3d(c.frame[0], c.frame[1], c.frame[2]);
    for (int r = 0; r < 3; ++r) {
      info.force_world += sign * local[r] *
                          Eigen::Vector3d(c.frame[3 * r], c.frame[3 * r + 1],
                                          c.frame[3 * r + 2]);
    }
    info.penetration_m = -c.dist;
    out.push_back(info);
  }
  return out;
}

absl::Status CellPhysics::SetProbePose(const Eigen::Isometry3d& X) {
  if (!X.matrix().allFinite()) {
    return absl::InvalidArgumentError("SetProbePose: pose is not finite");
  }
  const Eigen::Matrix3d R = X.linear();
  const double err =
      (R.transpose() * R - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (err > 1e-6 || R.determinant() < 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "SetProbePose: rotation is not a proper rotation (|R^T R - I| = "
        "%.1e, det %.3f)",
        err, R.determinant()));
  }
  X_world_probebody_ = X;
  return absl::OkStatus();
}

std::vector<PinState> CellPhysics::PinStates() const {
  const Eigen::Isometry3d X_mount_wp =
      frames_.X_world_mount.inverse() * *X_world("workpiece");
  std::vector<PinState> out;
  for (const PinInfo& p : info_.pins) {
    PinState s;
    s.hole = p.hole;
    const Eigen::Vector3d v = X_mount_wp * p.p_workpiece - p.p_mount;
    s.gap_m = v.z();
    s.lateral_offset_mount = Eigen::Vector3d(v.x(), v.y(), 0);
    s.lateral_offset_m = s.lateral_offset_mount.norm();
    s.engagement_m = p.height_m - s.gap_m;
    // The hole axis into the workpiece is -z_workpiece; the pin points +z.
    const double c = std::clamp(-X_mount_wp.linear().col(2).z(), -1.0, 1.0);
    s.tilt_rad = std::acos(c);
    s.engaged = s.engagement_m > 0 && s.lateral_offset_m < p.bore_radius_m;
    s.seated = s.engaged && s.gap_m < kSeatedGapM;
    out.push_back(s);
  }
  return out;
}

std::vector<HoleTruth> CellPhysics::WorkpieceHolesWorld() const {
  return HolesInWorld(scenario_.workpiece().holes(), *X_world("workpiece"));
}

std::vector<HoleTruth> CellPhysics::MountHolesWorld() const {
  return HolesInWorld(scenario_.mount().holes(), frames_.X_world_mount);
}

}  // namespace visforce::sim
