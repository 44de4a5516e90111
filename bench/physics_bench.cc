// Lockstep speed of the twin's physics: simulated seconds per wall second,
// as cellsim runs it (a joint update every 4 ms RSI cycle, the F/T read
// every 1 ms), with the workpiece seated on the pins and pressed onto the
// mount (~30 contacts), and in free motion for comparison. Median of 5 runs.
//
//   physics_bench [scenario.textproto] [simulated seconds per run]
//                 [step=S iterations=N tolerance=T cone_segments=N
//                  ring_boxes=N]
// The key=value arguments override the scenario's physics step and the
// PhysicsOptions defaults, to weigh a change before making it the default.
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "libs/geometry/statistics.h"
#include "libs/kinematics/kr210.h"
#include "sim/physics/cell_physics.h"
#include "sim/scenario_loader.h"

namespace {

using visforce::geometry::Joints;
using visforce::geometry::Median;
using visforce::sim::CellPhysics;

constexpr double kCycleS = 0.004;
constexpr double kSensorPeriodS = 0.001;

struct Rig {
  std::unique_ptr<CellPhysics> physics;
  visforce::sim::ScenarioFrames frames;
  Eigen::Isometry3d X_mount_wp_seated;

  // Through the true robot and grasp (the twin's errors are not what this
  // bench measures).
  Joints JointsFor(const Eigen::Isometry3d& X_mount_wp) const {
    const Eigen::Isometry3d X_base_tool =
        frames.X_world_base.inverse() * frames.X_world_mount * X_mount_wp *
        physics->errors().X_tool_workpiece.inverse();
    auto q = physics->errors().robot.EncoderJointsFor(
        X_base_tool, frames.X_flange_tool, physics->target_joints(),
        physics->travel());
    return q.ok() ? *q : physics->target_joints();
  }

  // Straight along the mount normal to `height` above the seat, 0.1 m/s.
  void MoveTo(double height) {
    const Eigen::Isometry3d X =
        frames.X_world_mount.inverse() * *physics->X_world("workpiece");
    const double h0 = X.translation().z();
    const int n =
        std::max(1, static_cast<int>(std::abs(h0 - height) / 0.1 / kCycleS));
    for (int i = 1; i <= n; ++i) {
      Eigen::Isometry3d target = X_mount_wp_seated;
      target.translation().z() += h0 + (height - h0) * i / n;
      (void)physics->SetJoints(JointsFor(target), kCycleS);
      physics->StepFor(kCycleS);
    }
  }
};

// Runs `seconds` of lockstep with a small joint dither (so nothing comes to
// rest) and returns simulated seconds per wall second (and per CPU second
// of this thread, less disturbed by other work on a shared machine).
double ThreadCpuS() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

double Run(Rig& rig, double seconds, int* contacts, double* per_cpu_s) {
  const Joints q0 = rig.physics->target_joints();
  const int cycles = static_cast<int>(seconds / kCycleS);
  const int reads = static_cast<int>(std::lround(kCycleS / kSensorPeriodS));
  double sink = 0;
  const auto start = std::chrono::steady_clock::now();
  const double cpu_start = ThreadCpuS();
  for (int c = 0; c < cycles; ++c) {
    Joints q = q0;
    q[5] += 2e-6 * std::sin(2 * 3.14159265358979 * 2.0 * c * kCycleS);
    (void)rig.physics->SetJoints(q, kCycleS);
    for (int r = 0; r < reads; ++r) {
      rig.physics->StepFor(kSensorPeriodS);
      sink += rig.physics->F_sensor().force.z();
    }
  }
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  *per_cpu_s = cycles * kCycleS / (ThreadCpuS() - cpu_start);
  *contacts = rig.physics->contact_count();
  if (!std::isfinite(sink)) std::printf("non-finite reading\n");
  return cycles * kCycleS / wall;
}

}  // namespace

int main(int argc, char** argv) {
  const std::string path = argc > 1
                               ? argv[1]
                               : std::string(VISFORCE_SOURCE_DIR) +
                                     "/sim/scenarios/paper_default.textproto";
  const double seconds = argc > 2 ? std::atof(argv[2]) : 5.0;
  auto scenario = visforce::sim::LoadScenarioFile(path);
  visforce::sim::PhysicsOptions options;
  double step_s = 0;
  for (int i = 3; i < argc; ++i) {
    const std::string arg = argv[i];
    const size_t eq = arg.find('=');
    const std::string key = arg.substr(0, eq);
    const double value = eq == std::string::npos
                             ? std::nan("")
                             : std::atof(arg.c_str() + eq + 1);
    if (key == "step") {
      step_s = value;
    } else if (key == "iterations") {
      options.solver_iterations = static_cast<int>(value);
    } else if (key == "tolerance") {
      options.solver_tolerance = value;
    } else if (key == "cone_segments") {
      options.cone_segments = static_cast<int>(value);
    } else if (key == "ring_boxes") {
      options.hole_ring_boxes = static_cast<int>(value);
    } else {
      std::fprintf(stderr, "unknown argument %s\n", arg.c_str());
      return 2;
    }
  }
  if (scenario.ok() && step_s > 0) scenario->set_physics_step_s(step_s);
  if (!scenario.ok()) {
    std::fprintf(stderr, "%s\n",
                 std::string(scenario.status().message()).c_str());
    return 1;
  }
  for (const bool contact : {true, false}) {
    std::vector<double> rates, cpu_rates;
    int contacts = 0;
    for (int run = 0; run < 5; ++run) {
      Rig rig;
      auto physics = CellPhysics::Create(*scenario, options);
      if (!physics.ok()) {
        std::fprintf(stderr, "%s\n",
                     std::string(physics.status().message()).c_str());
        return 1;
      }
      rig.physics = std::move(*physics);
      rig.frames = *visforce::sim::GetFrames(*scenario);
      rig.X_mount_wp_seated =
          visforce::sim::ComputeSeatedPose(*scenario)->X_mount_workpiece;
      if (contact) {
        // Onto the pins and 40 um into the face (~25 contacts: the whole
        // face bears, past the payload's sag and its tilt).
        rig.MoveTo(0.002);
        rig.MoveTo(-40e-6);
        rig.physics->StepFor(0.2);
      }
      double per_cpu = 0;
      rates.push_back(Run(rig, seconds, &contacts, &per_cpu));
      cpu_rates.push_back(per_cpu);
    }
    std::printf(
        "%s: %d contacts, median %.2f simulated s per wall s over 5 "
        "runs of %.1f s (min %.2f, max %.2f; %.2f per CPU s), step %.4f s\n",
        contact ? "seated and pressed" : "free motion", contacts, Median(rates),
        seconds, *std::min_element(rates.begin(), rates.end()),
        *std::max_element(rates.begin(), rates.end()), Median(cpu_rates),
        scenario->physics_step_s());
  }
  return 0;
}
