// Monte-Carlo insertion on the lockstep twin (sim/insertion_trial.h: the
// true workpiece at contact height off its seat, libs/motion's Insert law
// pushing it home, judged by the twin's truth): N trials, one thread per
// core, each with its own scenario seed (robot error, grasp offset, noise);
// prints the seated share, the stop reasons, and the distributions of the
// time to seat and of the peak true contact wrench.
//
//   insertion_bench [--trials=1000] [--threads=2] [--seed=1]
//                   [--radius_mm=3.0] [--tilt_deg=1.0] [--twist_deg=0.25]
//                   [--verbose] [--trace=N (every N-th cycle of trial 0)]
//                   [--trace_torque=X (... and each with true |T| > X N·m)]
//                   [--push_n= --max_speed_mps= --shank_speed_mps=
//                    --lateral_gain= --angular_gain= --tilt_gain=
//                    --pivot_gain= --min_pivot_radius_m= --seat_dwell_s=
//                    --seat_zone_m= --follow_lead=
//                    --wrench_filter_s= --wedge_push_n= --wedge_speed_mps=
//                    --shank_length_m=
//                    (InsertParams overrides)]
//                   [--seat_depth_sigma_mm=0.5 (the job's seat-depth error)]
//                   [--only=K (trial K of the draw alone) | --first=K
//                    (trials K.. of it: a draw split across runs)]
//                   [scenario.textproto]
#include <algorithm>
#include <cmath>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_format.h"
#include "libs/geometry/statistics.h"
#include "libs/kinematics/kr210.h"
#include "sim/insertion_trial.h"
#include "sim/scenario_loader.h"

namespace {

using visforce::geometry::Quantile;

bool Flag(const char* arg, const char* name, double* value) {
  const size_t n = std::strlen(name);
  if (std::strncmp(arg, name, n) != 0 || arg[n] != '=') return false;
  *value = std::atof(arg + n + 1);
  return true;
}

void PrintDistribution(const char* what, const std::vector<double>& v,
                       const char* unit) {
  if (v.empty()) return;
  std::printf("  %-22s p50 %7.2f  p95 %7.2f  p99 %7.2f  max %7.2f %s\n", what,
              Quantile(v, 0.5), Quantile(v, 0.95), Quantile(v, 0.99),
              *std::max_element(v.begin(), v.end()), unit);
}

}  // namespace

int main(int argc, char** argv) {
  double trials = 1000, threads = 2, seed = 1, radius_mm = 3.0,
         tilt_deg = 1.0, twist_deg = 0.25;
  bool verbose = false;
  double trace = 0;  // print every n-th cycle of the first trial
  double trace_torque = 0;  // ... and every cycle with a true |T| above this
  double max_s = 0;  // simulated, per trial; 0: the law's timeout + 10 s
  double hold = 0;     // --hold_below_thresholds=1: the paper's scheme
  double only = -1;    // --only=N: just trial N of the draw
  double first = 0;    // --first=N: trials N.. of the draw
  double pins = 1;     // --guide_pins=0: the law not told where the pins are
  double contacts = 0;  // --contacts=1: each traced cycle lists its contacts
  double depth_sigma_mm = 0.5;  // the job's seat-depth error (sigma)
  visforce::motion::InsertParams params;  // overridable below
  std::string path =
      std::string(VISFORCE_SOURCE_DIR) + "/sim/scenarios/paper_default.textproto";
  for (int i = 1; i < argc; ++i) {
    if (Flag(argv[i], "--trials", &trials) ||
        Flag(argv[i], "--threads", &threads) ||
        Flag(argv[i], "--seed", &seed) ||
        Flag(argv[i], "--radius_mm", &radius_mm) ||
        Flag(argv[i], "--tilt_deg", &tilt_deg) ||
        Flag(argv[i], "--twist_deg", &twist_deg) ||
        Flag(argv[i], "--trace", &trace) ||
        Flag(argv[i], "--trace_torque", &trace_torque) ||
        Flag(argv[i], "--push_n", &params.insertion_force_n) ||
        Flag(argv[i], "--max_speed_mps", &params.max_speed_mps) ||
        Flag(argv[i], "--shank_speed_mps", &params.shank_speed_mps) ||
        Flag(argv[i], "--lateral_gain", &params.lateral_gain_mps_per_n) ||
        Flag(argv[i], "--angular_gain", &params.angular_gain_rad_s_per_nm) ||
        Flag(argv[i], "--tilt_gain", &params.tilt_gain_rad_s_per_nm) ||
        Flag(argv[i], "--pivot_gain", &params.pivot_gain_rad_s_per_nm) ||
        Flag(argv[i], "--cone_tilt_gain",
             &params.cone_tilt_gain_rad_s_per_nm) ||
        Flag(argv[i], "--pivot_min_push_n", &params.pivot_min_push_n) ||
        Flag(argv[i], "--min_pivot_radius_m", &params.min_pivot_radius_m) ||
        Flag(argv[i], "--seat_dwell_s", &params.seat_dwell_s) ||
        Flag(argv[i], "--max_s", &max_s) ||
        Flag(argv[i], "--seat_zone_m", &params.seat_zone_m) ||
        Flag(argv[i], "--hold_below_thresholds", &hold) ||
        Flag(argv[i], "--guide_pins", &pins) ||
        Flag(argv[i], "--only", &only) ||
        Flag(argv[i], "--first", &first) ||
        Flag(argv[i], "--contacts", &contacts) ||
        Flag(argv[i], "--seat_depth_sigma_mm", &depth_sigma_mm) ||
        Flag(argv[i], "--jam_gain", &params.jam_gain_rad_s_per_nm) ||
        Flag(argv[i], "--wedge_push_n", &params.wedge_push_n) ||
        Flag(argv[i], "--wedge_speed_mps", &params.wedge_speed_mps) ||
        Flag(argv[i], "--shank_length_m", &params.shank_length_m) ||
        Flag(argv[i], "--timeout_s", &params.timeout_s) ||
        Flag(argv[i], "--jam_cop_radius_m", &params.jam_cop_radius_m) ||
        Flag(argv[i], "--jam_max_rate", &params.jam_max_rate_rad_s) ||
        Flag(argv[i], "--jam_seat_rate", &params.jam_seat_rate_rad_s) ||
        Flag(argv[i], "--follow_lead", &params.follow_lead) ||
        Flag(argv[i], "--wrench_filter_s", &params.wrench_filter_s) ||
        Flag(argv[i], "--force_threshold_n", &params.force_threshold_n) ||
        Flag(argv[i], "--torque_threshold_nm", &params.torque_threshold_nm) ||
        Flag(argv[i], "--release_fraction", &params.release_fraction) ||
        Flag(argv[i], "--follow_force_n", &params.follow_force_n) ||
        Flag(argv[i], "--axial_gain", &params.axial_gain_mps_per_n) ||
        Flag(argv[i], "--seat_speed_mps", &params.seat_speed_mps) ||
        Flag(argv[i], "--seat_axial_gain",
             &params.seat_axial_gain_mps_per_n) ||
        Flag(argv[i], "--max_s", &max_s)) {
      continue;
    }
    if (std::strcmp(argv[i], "--verbose") == 0) {
      verbose = true;
    } else if (argv[i][0] == '-') {
      std::fprintf(stderr, "unknown flag %s\n", argv[i]);
      return 2;
    } else {
      path = argv[i];
    }
  }
  auto scenario = visforce::sim::LoadScenarioFile(path);
  if (!scenario.ok()) {
    std::fprintf(stderr, "%s\n", std::string(scenario.status().message()).c_str());
    return 1;
  }
  const double kDeg = visforce::kinematics::kDegToRad;
  std::vector<visforce::sim::InsertionTrialSpec> specs =
      visforce::sim::DrawInsertionTrials(
          *scenario, static_cast<int>(trials), static_cast<uint64_t>(seed),
          radius_mm * 1e-3, tilt_deg * kDeg, twist_deg * kDeg);
  for (visforce::sim::InsertionTrialSpec& spec : specs) {
    spec.params = params;
    spec.seat_depth_sigma_m = depth_sigma_mm * 1e-3;
    spec.params.hold_below_thresholds = hold != 0;
    spec.guide_pins = pins != 0;
    spec.max_s = max_s > 0 ? max_s : params.timeout_s + 10.0;
  }
  // Printed trial numbers stay the draw's.
  size_t offset = 0;
  if (only >= 0 && only < specs.size()) {
    offset = static_cast<size_t>(only);
    specs = {specs[offset]};
  } else if (first > 0) {
    offset = std::min(static_cast<size_t>(first), specs.size());
    specs.erase(specs.begin(), specs.begin() + static_cast<long>(offset));
  }
  if ((trace > 0 || trace_torque > 0) && !specs.empty()) {
    auto cycle = std::make_shared<int>(0);
    const Eigen::Isometry3d X_mount_world =
        visforce::sim::GetFrames(*scenario)->X_world_mount.inverse();
    specs[0].observer = [cycle, trace, trace_torque, contacts, X_mount_world,
                         kDeg](visforce::sim::LockstepMotion& m) {
      static visforce::geometry::Joints last{};
      const auto& s = m.control().snapshot();
      double dq = 0;
      for (int k = 0; k < 6; ++k) {
        dq = std::max(dq, std::abs(s.commanded[k] - last[k]));
      }
      last = s.commanded;
      const bool every = trace > 0 && *cycle % static_cast<int>(trace) == 0;
      const bool loaded = trace_torque > 0 &&
                          m.cycle_contact_mean().torque.norm() > trace_torque;
      ++*cycle;
      if (!every && !loaded) return;
      std::printf("dq %.2e ", dq);
      const auto& w = m.cycle_contact_mean();
      const auto pins = m.physics().PinStates();
      const auto& rec = m.records();
      std::printf(
          "c %5d %-11s depth %6.2f mm | truth F %6.1f %6.1f %6.1f T %5.2f "
          "%5.2f %5.2f | law F %6.1f %6.1f %6.1f T %5.2f %5.2f %5.2f | V "
          "%6.3f %6.3f %6.3f W %6.4f %6.4f %6.4f | gap %6.2f %6.2f lat %5.2f "
          "%5.2f tilt %5.2f %5.2f deg\n",
          *cycle - 1, visforce::motion::MotionPhaseName(s.move.phase),
          rec.empty() ? 0 : rec.back().depth_m * 1e3, w.force.x(), w.force.y(),
          w.force.z(), w.torque.x(), w.torque.y(), w.torque.z(), s.F_tool[0],
          s.F_tool[1], s.F_tool[2], s.T_tool[0], s.T_tool[1], s.T_tool[2],
          rec.empty() ? 0 : rec.back().V_tool[0] * 1e3,
          rec.empty() ? 0 : rec.back().V_tool[1] * 1e3,
          rec.empty() ? 0 : rec.back().V_tool[2] * 1e3,
          rec.empty() ? 0 : rec.back().W_tool[0],
          rec.empty() ? 0 : rec.back().W_tool[1],
          rec.empty() ? 0 : rec.back().W_tool[2], pins[0].gap_m * 1e3,
          pins[1].gap_m * 1e3, pins[0].lateral_offset_m * 1e3,
          pins[1].lateral_offset_m * 1e3, pins[0].tilt_rad / kDeg,
          pins[1].tilt_rad / kDeg);
      if (contacts == 0) return;
      {
        const auto fs = m.physics().F_sensor();
        std::printf("    sensor (raw, sensor frame) F %7.2f %7.2f %7.2f T %6.2f "
                    "%6.2f %6.2f\n",
                    fs.force.x(), fs.force.y(), fs.force.z(), fs.torque.x(),
                    fs.torque.y(), fs.torque.z());
      }
      // Each contact on the workpiece: its position and the force on the
      // workpiece, in the mount frame.
      for (const auto& c : m.physics().Contacts()) {
        const Eigen::Vector3d p = X_mount_world * c.p_world;
        const Eigen::Vector3d f = X_mount_world.linear() * c.force_world;
        std::printf("    %-10s %-10s at %8.2f %8.2f %7.2f mm  F %7.2f %7.2f "
                    "%7.2f N  pen %.3f um\n",
                    c.workpiece_geom.c_str(), c.other_geom.c_str(),
                    p.x() * 1e3, p.y() * 1e3, p.z() * 1e3, f.x(), f.y(),
                    f.z(), c.penetration_m * 1e6);
      }
    };
  }
  std::vector<visforce::sim::InsertionTrialResult> results(specs.size());
  std::vector<std::string> errors(specs.size());
  std::atomic<size_t> next{0};
  std::mutex print_mu;
  const auto wall0 = std::chrono::steady_clock::now();
  std::vector<std::thread> pool;
  for (int t = 0; t < std::max(1, static_cast<int>(threads)); ++t) {
    pool.emplace_back([&] {
      for (size_t i = next++; i < specs.size(); i = next++) {
        auto r = visforce::sim::RunInsertionTrial(*scenario, specs[i]);
        if (!r.ok()) {
          errors[i] = std::string(r.status().message());
        } else {
          results[i] = *r;
        }
        if (verbose) {
          const auto& s = specs[i];
          // The seated push's centre of pressure (none unless seated).
          const std::string cop =
              results[i].seat_cop_radius_m >= 0
                  ? absl::StrFormat("cop %.0f mm (pin %.0f mm)",
                                    results[i].seat_cop_radius_m * 1e3,
                                    results[i].seat_cop_to_pin_m * 1e3)
                  : "cop -";
          std::lock_guard<std::mutex> lock(print_mu);
          std::printf(
              "%4zu off %5.2f %5.2f mm r %5.2f %5.2f %5.2f deg pin %.2f mm: "
              "%s lat %5.1f N T %5.2f N·m (%.1f s %.1f mm %s, %d free steps; "
              "resting %.2f) push %5.1f N "
              "(%.1f s %.1f mm %s) t %6.2f s depth %.2f of %.2f mm "
              "(seat %.2f) %s\n",
              offset + i, s.dx_m * 1e3, s.dy_m * 1e3, s.rx_rad / kDeg,
              s.ry_rad / kDeg, s.rz_rad / kDeg,
              results[i].start_pin_offset_m * 1e3,
              !errors[i].empty() ? errors[i].c_str()
              : results[i].law_done && results[i].pins_seated
                  ? "seated"
                  : visforce::motion::FormatStop(results[i].stop).c_str(),
              results[i].peak_lateral_n, results[i].peak_torque_nm,
              results[i].peak_torque_at_s,
              results[i].peak_torque_depth_m * 1e3,
              visforce::motion::MotionPhaseName(results[i].peak_torque_phase),
              results[i].peak_torque_free_steps,
              results[i].peak_resting_torque_nm, results[i].peak_push_n,
              results[i].peak_push_at_s,
              results[i].peak_push_depth_m * 1e3,
              visforce::motion::MotionPhaseName(results[i].peak_push_phase),
              results[i].time_s, results[i].depth_m * 1e3,
              results[i].seat_depth_m * 1e3,
              results[i].true_seat_depth_m * 1e3,
              cop.c_str());
        }
      }
    });
  }
  for (std::thread& t : pool) t.join();
  const double wall =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0)
          .count();

  std::map<std::string, int> outcomes;
  std::vector<double> t_seat, lateral, torque, overshoot, step_force,
      chatter_cycles, chatter_steps, seat_cop, seat_cop_pin, resting_torque;
  int peak_in_chatter = 0;
  double simulated = 0;
  const double push = specs.empty() ? 0 : specs[0].params.insertion_force_n;
  for (size_t i = 0; i < specs.size(); ++i) {
    const auto& r = results[i];
    simulated += r.time_s;
    if (!errors[i].empty()) {
      ++outcomes["setup error: " + errors[i]];
      continue;
    }
    const bool ok = r.law_done && r.pins_seated;
    ++outcomes[ok ? "seated"
               : r.law_done ? "done but not seated (truth)"
                            : visforce::motion::StopReasonName(r.stop.reason)];
    if (ok) t_seat.push_back(r.time_s);
    if (ok && r.seat_cop_radius_m >= 0) {
      seat_cop.push_back(r.seat_cop_radius_m * 1e3);
      seat_cop_pin.push_back(r.seat_cop_to_pin_m * 1e3);
    }
    lateral.push_back(r.peak_lateral_n);
    torque.push_back(r.peak_torque_nm);
    resting_torque.push_back(r.peak_resting_torque_nm);
    if (r.peak_torque_free_steps > 0) ++peak_in_chatter;
    overshoot.push_back(r.peak_push_n - push);
    step_force.push_back(r.peak_step_force_n);
    chatter_cycles.push_back(100 * r.chatter_cycle_share);
    chatter_steps.push_back(100 * r.chatter_step_share);
  }
  std::printf(
      "insertion Monte-Carlo on the lockstep twin: %zu trials (%s), offsets "
      "in a %.1f mm disc (both pins within it), +-%.2f deg tilt, +-%.2f deg "
      "about the normal, push %.0f N\n",
      specs.size(), path.c_str(), radius_mm, tilt_deg, twist_deg, push);
  for (const auto& [what, n] : outcomes) {
    std::printf("  %-40s %5d (%.1f%%)\n", what.c_str(), n,
                100.0 * n / static_cast<double>(specs.size()));
  }
  PrintDistribution("time to seat", t_seat, "s (simulated)");
  PrintDistribution("peak lateral |F|", lateral, "N (truth, 4 ms means)");
  PrintDistribution("peak |T|", torque, "N·m");
  PrintDistribution("... without chatter", resting_torque,
                    "N·m (cycles with every step in contact)");
  std::printf("  %-22s %d of %zu trials\n", "... peak in a chatter",
              peak_in_chatter, torque.size());
  PrintDistribution("axial overshoot", overshoot, "N above the push");
  PrintDistribution("peak |F| of one step", step_force, "N (0.5 ms steps)");
  PrintDistribution("seated: push's centre", seat_cop,
                    "mm from the axis (the law's, over its dwell)");
  if (!seat_cop_pin.empty()) {
    std::printf("  %-22s min %7.2f mm\n", "... from the nearest pin",
                *std::min_element(seat_cop_pin.begin(), seat_cop_pin.end()));
  }
  PrintDistribution("chatter: loaded cycles", chatter_cycles,
                    "% with a contact-free step");
  PrintDistribution("chatter: their steps", chatter_steps,
                    "% contact-free");
  std::printf(
      "  wall %.1f s on %d threads: %.2f simulated s per wall s per thread "
      "(shared machine: noisy)\n",
      wall, static_cast<int>(threads),
      simulated / wall / std::max(1.0, threads));
  return 0;
}
