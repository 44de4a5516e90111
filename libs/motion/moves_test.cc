// MoveLinear's planning (pure: libs/motion against the KR210 model): the
// tool on the straight line at every cycle, the synchronized trapezoid, the
// joint speeds, and the refusals naming the point along the path.
#include "libs/motion/moves.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "libs/motion/path_law.h"

namespace visforce::motion {
namespace {

using kinematics::kDegToRad;
using ::testing::HasSubstr;

// The scenario's robot.initial_joints (the stand-off region of the cell).
constexpr Joints kInitial = {-0.2256025, -1.2373490, 2.0653887,
                             -0.4356625, -0.8766134, 0.2894394};

CellModel ShippedCell() {
  CellModel cell;
  cell.X_flange_tool.translation() = Eigen::Vector3d(0.32, 0, 0);
  cell.X_flange_tool.linear() =
      Eigen::AngleAxisd(90 * kDegToRad, Eigen::Vector3d::UnitY())
          .toRotationMatrix();
  return cell;
}

ControlSnapshot IdleAt(const Joints& q) {
  ControlSnapshot s;
  s.mode = ControlMode::kIdle;
  s.has_telegram = true;
  s.measured = s.commanded = s.session_start = q;
  s.max_following_error_rad = 2 * kDegToRad;
  s.tool.checked = s.tool.ok = true;
  return s;
}

class MoveLinearTest : public ::testing::Test {
 protected:
  Eigen::Isometry3d Fk(const Joints& q) const {
    return *kin_.Forward(q, cell_.X_flange_tool);
  }
  const PathLaw& Plan(const Eigen::Isometry3d& target, double v, double w) {
    auto law = PrepareMoveLinear(cell_, IdleAt(kInitial), target, v, w);
    EXPECT_TRUE(law.ok()) << law.status();
    law_ = *std::move(law);
    return dynamic_cast<const PathLaw&>(*law_);
  }

  CellModel cell_ = ShippedCell();
  kinematics::Kr210Kinematics kin_ = *kinematics::Kr210Kinematics::Create();
  std::unique_ptr<MotionLaw> law_;
};

TEST_F(MoveLinearTest, TheToolStaysOnTheLineWithASynchronizedTrapezoid) {
  const Eigen::Isometry3d X0 = Fk(kInitial);
  Eigen::Isometry3d X1 = X0;
  X1.translation() += Eigen::Vector3d(0.12, -0.05, 0.09);  // 158 mm
  X1.linear() =
      X0.linear() *
      Eigen::AngleAxisd(8 * kDegToRad, Eigen::Vector3d(1, 2, 0).normalized())
          .toRotationMatrix();
  const double v = 0.1, w = 0.5;
  const PathLaw& law = Plan(X1, v, w);
  EXPECT_EQ(law.kind(), MotionKind::kLinear);
  EXPECT_TRUE(law.cartesian());
  const std::vector<Joints>& path = law.path();
  const double L = (X1.translation() - X0.translation()).norm();
  // Length dominates: L / v + the ramp.
  EXPECT_NEAR(law.planned_duration_s(), L / v + kLinearRampS, 1e-9);
  EXPECT_EQ(
      path.size(),
      static_cast<size_t>(std::ceil(law.planned_duration_s() / 0.004)) + 1);
  const Eigen::Vector3d u = (X1.translation() - X0.translation()) / L;
  const double angle =
      Eigen::AngleAxisd(X0.linear().transpose() * X1.linear()).angle();
  double prev_s = 0, peak_speed = 0, peak_accel = 0, prev_speed = 0;
  for (size_t k = 0; k < path.size(); ++k) {
    const Eigen::Isometry3d X = Fk(path[k]);
    const Eigen::Vector3d d = X.translation() - X0.translation();
    const double s = d.dot(u) / L;
    // On the line (independent of the planner: FK of its joints).
    EXPECT_LT((d - s * L * u).norm(), 1e-7) << "cycle " << k;
    // The rotation synchronized with the length.
    const double a =
        Eigen::AngleAxisd(X0.linear().transpose() * X.linear()).angle();
    EXPECT_NEAR(a, s * angle, 1e-6) << "cycle " << k;
    EXPECT_GE(s, prev_s - 1e-12);
    if (k > 0) {
      const double speed = (s - prev_s) * L / 0.004;
      peak_speed = std::max(peak_speed, speed);
      if (k > 1)
        peak_accel = std::max(peak_accel, std::abs(speed - prev_speed) / 0.004);
      prev_speed = speed;
    }
    prev_s = s;
  }
  EXPECT_NEAR(peak_speed, v, 1e-3 * v);
  EXPECT_LT(peak_accel, v / kLinearRampS * 1.05);
  const Eigen::Isometry3d end = Fk(path.back());
  EXPECT_LT((end.translation() - X1.translation()).norm(), 1e-8);
  EXPECT_LT(Eigen::AngleAxisd(end.linear().transpose() * X1.linear()).angle(),
            1e-8);
}

TEST_F(MoveLinearTest, SlowsToTheJointSpeedsWhenAskedForMore) {
  // Near the wrist singularity (A5 -15 deg) a small turn of the tool takes
  // large, opposite turns of A4 and A6: at 3 rad/s they cannot keep up.
  Joints start = kInitial;
  start[4] = -15 * kDegToRad;
  Joints turned = start;
  turned[3] += 60 * kDegToRad;
  turned[5] -= 60 * kDegToRad;
  const Eigen::Isometry3d X0 = Fk(start);
  const Eigen::Isometry3d X1 = Fk(turned);
  auto made = PrepareMoveLinear(cell_, IdleAt(start), X1, kMaxLinearSpeedMps,
                                kMaxAngularSpeedRadS);
  ASSERT_TRUE(made.ok()) << made.status();
  law_ = *std::move(made);
  const PathLaw& law = dynamic_cast<const PathLaw&>(*law_);
  const double angle =
      Eigen::AngleAxisd(X0.linear().transpose() * X1.linear()).angle();
  const double length = (X1.translation() - X0.translation()).norm();
  const double unslowed =
      std::max(2 * std::sqrt(angle * kLinearRampS / kMaxAngularSpeedRadS),
               2 * std::sqrt(length * kLinearRampS / kMaxLinearSpeedMps));
  ASSERT_LT(angle, kMaxAngularSpeedRadS * kLinearRampS);  // a triangle
  ASSERT_LT(length, kMaxLinearSpeedMps * kLinearRampS);
  EXPECT_GT(law.planned_duration_s(), 1.2 * unslowed);
  const auto& p = kin_.parameters();
  double worst = 0;
  for (size_t k = 1; k < law.path().size(); ++k) {
    for (int i = 0; i < 6; ++i) {
      worst =
          std::max(worst, std::abs(law.path()[k][i] - law.path()[k - 1][i]) /
                              0.004 / p.limits[i].max_speed_rad_s);
    }
  }
  EXPECT_LE(worst, 1.0);
  EXPECT_GT(worst, 0.9);  // slowed just enough
}

TEST_F(MoveLinearTest, RefusesUnreachablePathsNamingThePoint) {
  Eigen::Isometry3d X1 = Fk(kInitial);
  X1.translation() += Eigen::Vector3d(2.5, 0, 0);
  auto law = PrepareMoveLinear(cell_, IdleAt(kInitial), X1, 0.25, 0.5);
  ASSERT_EQ(law.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(law.status().message(), HasSubstr("unreachable at t = "));
  EXPECT_THAT(law.status().message(), HasSubstr("tool at ("));
}

TEST_F(MoveLinearTest, RefusesAPathOverAJointLimitNamingTheAxis) {
  Joints q = kInitial;
  q[5] = 345 * kDegToRad;  // A6 range is +-350 deg
  Joints beyond = q;
  beyond[5] += 20 * kDegToRad;
  auto law = PrepareMoveLinear(cell_, IdleAt(q), Fk(beyond), 0.25, 0.5);
  ASSERT_EQ(law.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(law.status().message(), HasSubstr("crosses a joint limit"));
  EXPECT_THAT(law.status().message(), HasSubstr("A6"));
}

TEST_F(MoveLinearTest, RefusesAPathThroughTheWristSingularity) {
  Joints a = kInitial, b = kInitial;
  a[4] = 12 * kDegToRad;
  b[4] = -12 * kDegToRad;
  auto law = PrepareMoveLinear(cell_, IdleAt(a), Fk(b), 0.25, 0.5);
  ASSERT_EQ(law.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(law.status().message(), HasSubstr("singularity"));
}

TEST_F(MoveLinearTest, RefusesBadSpeedsAndAFailingToolCheck) {
  const Eigen::Isometry3d X = Fk(kInitial);
  for (const auto& [v, w] : {std::pair{0.0, 0.5},
                             {-1.0, 0.5},
                             {3.0, 0.5},
                             {0.25, 0.0},
                             {0.25, NAN}}) {
    EXPECT_EQ(
        PrepareMoveLinear(cell_, IdleAt(kInitial), X, v, w).status().code(),
        absl::StatusCode::kInvalidArgument)
        << v << " " << w;
  }
  ControlSnapshot s = IdleAt(kInitial);
  s.tool.ok = false;
  auto law = PrepareMoveLinear(cell_, s, X, 0.25, 0.5);
  EXPECT_EQ(law.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(law.status().message(), HasSubstr("tool mismatch"));
}

}  // namespace
}  // namespace visforce::motion
