// Memory and time of the largest requests the solvers accept (issue 13).
//
// For SolveHandEye (kRefined, up to kMaxHandEyeSamples samples) and robust
// RegisterPointSets (up to kMaxRegistrationPoints holes) it runs each case
// in a child process and prints its wall time and peak resident memory
// (the child's ru_maxrss), so the cases do not share a high-water mark.
// The "all pairs" row forms every relative motion (max_pair_step = n - 1),
// as the hand-eye solvers did before the spread pairs. Not a test: numbers
// depend on the machine and its load.
// Usage: solver_limits_bench [--before]  (--before adds all pairs at 2000
// samples: ~1 min and >1 GB)

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "libs/calibration/hand_eye.h"
#include "libs/geometry/rotation.h"
#include "libs/geometry/transform.h"
#include "libs/registration/registration.h"

namespace {

using visforce::calibration::HandEyeOptions;
using visforce::calibration::HandEyeSample;

constexpr double kDeg = M_PI / 180.0;

using visforce::geometry::MakeTransform;

// n samples of a tool-down cell: +-25 deg tilts, +-0.1 m shifts; tracker
// 0.2 mm / 1 mrad, robot 0.05 mm / 0.01 deg.
std::vector<HandEyeSample> HandEyeSamples(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> g(0, 1);
  auto g3 = [&] { return Eigen::Vector3d(g(rng), g(rng), g(rng)); };
  auto u3 = [&] { return Eigen::Vector3d(u(rng), u(rng), u(rng)); };
  const Eigen::Isometry3d A = MakeTransform(visforce::geometry::ExpSO3(u3()),
                                            Eigen::Vector3d(2.0, -0.5, 0.8));
  const Eigen::Isometry3d C = MakeTransform(visforce::geometry::ExpSO3(u3()),
                                            Eigen::Vector3d(0.05, 0, 0.14));
  const Eigen::Isometry3d nominal =
      MakeTransform(visforce::geometry::ExpSO3(Eigen::Vector3d(0, M_PI, 0)),
                    Eigen::Vector3d(1.6, 0.2, 1.1));
  std::vector<HandEyeSample> out;
  for (int i = 0; i < n; ++i) {
    const Eigen::Isometry3d B =
        nominal *
        MakeTransform(visforce::geometry::ExpSO3(25 * kDeg * u3()), 0.1 * u3());
    const Eigen::Isometry3d D = A * B * C;
    HandEyeSample s;
    s.X_world_eebody =
        MakeTransform(D.linear() * visforce::geometry::ExpSO3(1e-3 * g3()),
                      D.translation() + 2e-4 * g3());
    s.X_base_tool =
        MakeTransform(B.linear() * visforce::geometry::ExpSO3(1.7e-4 * g3()),
                      B.translation() + 5e-5 * g3());
    out.push_back(s);
  }
  return out;
}

// Runs `work` in a child; prints the child's wall time and peak RSS.
void Measure(const std::string& label, const std::function<bool()>& work) {
  std::fflush(stdout);
  const auto start = std::chrono::steady_clock::now();
  const pid_t pid = fork();
  if (pid == 0) _exit(work() ? 0 : 1);
  int status = 0;
  rusage usage{};
  wait4(pid, &status, 0, &usage);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start)
          .count();
  std::printf("%-44s %8.2f s %9.1f MB  %s\n", label.c_str(), seconds,
              usage.ru_maxrss / 1024.0,
              WIFEXITED(status) && WEXITSTATUS(status) == 0 ? "ok" : "FAILED");
}

bool SolveHandEye(int n, bool all_pairs) {
  const std::vector<HandEyeSample> samples = HandEyeSamples(n, 7);
  HandEyeOptions o;
  if (all_pairs) o.max_pair_step = n - 1;
  const auto r = visforce::calibration::SolveHandEye(samples, o);
  if (!r.ok()) std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
  return r.ok();
}

bool RegisterRobust(int n) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  std::normal_distribution<double> g(0, 1e-4);
  const Eigen::Isometry3d M =
      MakeTransform(visforce::geometry::ExpSO3(Eigen::Vector3d(0.1, -0.2, 0.3)),
                    Eigen::Vector3d(0.2, 0.1, -0.3));
  visforce::registration::PointList wp, mount;
  for (int i = 0; i < n; ++i) {
    wp.emplace_back(u(rng), u(rng), 1.5 + 0.2 * u(rng));
    mount.push_back(M * wp.back() + Eigen::Vector3d(g(rng), g(rng), g(rng)));
    if (i % 100 == 7) mount.back() += Eigen::Vector3d(3e-3, 0, 0);
  }
  visforce::registration::RegistrationOptions o;
  o.method = visforce::registration::RegistrationMethod::kRobust;
  const auto r = visforce::registration::RegisterPointSets(wp, mount, o);
  if (!r.ok()) std::fprintf(stderr, "%s\n", r.status().ToString().c_str());
  return r.ok();
}

}  // namespace

int main(int argc, char** argv) {
  const bool before = argc > 1 && std::strcmp(argv[1], "--before") == 0;
  std::printf("%-44s %10s %12s\n", "case", "wall", "peak RSS");
  for (int n : {100, 1000}) {
    Measure("SolveHandEye " + std::to_string(n) + " samples",
            [n] { return SolveHandEye(n, false); });
  }
  Measure("SolveHandEye 1000 samples, all pairs (before)",
          [] { return SolveHandEye(1000, true); });
  if (before) {
    Measure("SolveHandEye 2000 samples, all pairs (before)",
            [] { return SolveHandEye(2000, true); });
  }
  {
    Measure("SolveHandEye " +
                std::to_string(visforce::calibration::kMaxHandEyeSamples) +
                " samples (the limit)",
            [] {
              return SolveHandEye(visforce::calibration::kMaxHandEyeSamples,
                                  false);
            });
  }
  for (int n : {100, 1000}) {
    Measure("RegisterPointSets robust " + std::to_string(n) + " holes",
            [n] { return RegisterRobust(n); });
  }
  {
    Measure(
        "RegisterPointSets robust " +
            std::to_string(visforce::registration::kMaxRegistrationPoints) +
            " holes (the limit)",
        [] {
          return RegisterRobust(visforce::registration::kMaxRegistrationPoints);
        });
  }
  return 0;
}
