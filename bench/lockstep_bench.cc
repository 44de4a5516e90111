// Lockstep speed of the whole twin (sim/lockstep.h: MuJoCo physics, the
// KR C4 model answering RSI every 4 ms, the F/T sensor sampled at its rate,
// the tracker solving its frames) with visforce-motion's RsiControl as
// the caller's RSI controller: simulated seconds per wall second with the
// workpiece moved onto the pins and 40 um into the mount face by MoveJoints
// (contact: the whole face bears, ~25 contacts; 10 um left the sag's tilt
// on one edge), and standing free for comparison. Median of 3 runs.
//
//   lockstep_bench [scenario.textproto] [simulated seconds per run]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "libs/geometry/statistics.h"
#include "libs/kinematics/kr210.h"
#include "libs/motion/moves.h"
#include "libs/motion/rsi_control.h"
#include "sim/lockstep.h"
#include "sim/scenario_loader.h"

namespace {

using visforce::geometry::Joints;
using visforce::geometry::Median;

struct Result {
  double rate = 0;  // simulated s per wall s
  int contacts = 0;
  double force_z = 0;  // last F/T Fz, counts converted by the record's caller
  size_t records = 0, frames = 0, telegrams = 0;
};

// Moves and waits; false if the move failed.
bool MoveAndWait(visforce::sim::LockstepCell& cell,
                 visforce::motion::RsiControl& control, const Joints& q,
                 double fraction) {
  auto law = visforce::motion::PrepareMoveJoints(
      control.cell(), control.snapshot(), q, fraction);
  std::unique_ptr<visforce::motion::MotionLaw> retired;
  if (!law.ok() || control.Start(*std::move(law), &retired) == 0) return false;
  for (int i = 0; i < 20000; ++i) {
    cell.StepFor(0.004);
    const auto mode = control.snapshot().mode;
    if (mode != visforce::motion::ControlMode::kMoving &&
        mode != visforce::motion::ControlMode::kStopping) {
      break;
    }
  }
  const auto& move = control.snapshot().move;
  if (move.result != visforce::motion::MoveResult::kDone) {
    std::fprintf(stderr, "move failed: %s (twin's controller: %s)\n",
                 visforce::motion::FormatStop(move.stop).c_str(),
                 cell.robot().status().stop_message.c_str());
    return false;
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string path = argc > 1
                               ? argv[1]
                               : std::string(VISFORCE_SOURCE_DIR) +
                                     "/sim/scenarios/paper_default.textproto";
  const double seconds = argc > 2 ? std::atof(argv[2]) : 5.0;
  auto scenario = visforce::sim::LoadScenarioFile(path);
  if (!scenario.ok()) {
    std::fprintf(stderr, "%s\n", std::string(scenario.status().message()).c_str());
    return 1;
  }
  const auto frames = *visforce::sim::GetFrames(*scenario);
  const Eigen::Isometry3d X_mount_seated =
      visforce::sim::ComputeSeatedPose(*scenario)->X_mount_workpiece;
  // Joints that put the workpiece `height` above its seat along the mount
  // normal, nearest to `near`, through the twin's true robot and grasp (its
  // errors are not what this bench measures).
  const auto joints_at = [&](const visforce::sim::LockstepCell& cell,
                             double height, const Joints& near) {
    Eigen::Isometry3d X_mount_wp = X_mount_seated;
    X_mount_wp.translation().z() += height;
    const Eigen::Isometry3d X_base_tool =
        frames.X_world_base.inverse() * frames.X_world_mount * X_mount_wp *
        cell.errors().X_tool_workpiece.inverse();
    return cell.errors().robot.EncoderJointsFor(
        X_base_tool, frames.X_flange_tool, near, cell.physics().travel());
  };

  std::vector<double> create_s;
  for (const bool contact : {true, false}) {
    std::vector<double> rates;
    Result last;
    for (int run = 0; run < 3; ++run) {
      const auto created = std::chrono::steady_clock::now();
      auto cell = visforce::sim::LockstepCell::Create(*scenario);
      create_s.push_back(std::chrono::duration<double>(
                             std::chrono::steady_clock::now() - created)
                             .count());
      auto control = visforce::motion::RsiControl::Create({});
      if (!cell.ok() || !control.ok()) {
        std::fprintf(stderr, "cannot create the cell\n");
        return 1;
      }
      (*cell)->SetRsiController(
          [&control](const visforce::drivers::rsi::RobotState& t)
              -> std::optional<visforce::drivers::rsi::SensorReply> {
            auto reply = (*control)->OnTelegram(t, {});
            if (!reply.ok()) return std::nullopt;
            reply->ipoc = t.ipoc;  // what RsiServer does on the wire
            return *reply;
          });
      (*cell)->StepFor(0.02);  // the first telegrams start the session
      if (contact) {
        const Joints now = (*control)->snapshot().commanded;
        auto above = joints_at(**cell, 0.002, now);
        auto pressed = above.ok() ? joints_at(**cell, -40e-6, *above) : above;
        if (!pressed.ok() || !MoveAndWait(**cell, **control, *above, 0.1) ||
            !MoveAndWait(**cell, **control, *pressed, 0.01)) {
          std::fprintf(stderr, "could not reach the seat\n");
          return 1;
        }
        (*cell)->StepFor(0.2);
      }
      (*cell)->TakeTelegrams();
      (*cell)->TakeFtRecords();
      (*cell)->TakeTrackerFrames();
      const auto start = std::chrono::steady_clock::now();
      (*cell)->StepFor(seconds);
      const double wall = std::chrono::duration<double>(
                              std::chrono::steady_clock::now() - start)
                              .count();
      rates.push_back(seconds / wall);
      last.contacts = (*cell)->physics().contact_count();
      last.force_z = (*cell)->physics().F_sensor().force.z();
      last.telegrams = (*cell)->TakeTelegrams().size();
      last.records = (*cell)->TakeFtRecords().size();
      last.frames = (*cell)->TakeTrackerFrames().size();
    }
    std::printf(
        "%s: %d contacts, Fz_sensor %.1f N; median %.2f simulated s per wall "
        "s over 3 runs of %.1f s (min %.2f, max %.2f); per run %zu RSI "
        "telegrams, %zu F/T records, %zu tracker frames; physics step %.4f "
        "s\n",
        contact ? "seated by MoveJoints, pressed 40 um" : "free, at rest",
        last.contacts, last.force_z, Median(rates), seconds,
        *std::min_element(rates.begin(), rates.end()),
        *std::max_element(rates.begin(), rates.end()), last.telegrams,
        last.records, last.frames, scenario->physics_step_s());
  }
  std::printf(
      "LockstepCell::Create (MuJoCo model and data, 50 ms settle): median "
      "%.1f ms over %zu\n",
      Median(create_s) * 1e3, create_s.size());
  return 0;
}
