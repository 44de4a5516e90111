#include "libs/kinematics/kr210.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <set>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace visforce::kinematics {
namespace {

using geometry::Joints;
using geometry::kNumJoints;

using ::testing::HasSubstr;

constexpr double kDeg = kDegToRad;

Kr210Kinematics MakeRobot() {
  absl::StatusOr<Kr210Kinematics> robot = Kr210Kinematics::Create();
  EXPECT_TRUE(robot.ok()) << robot.status();
  return *robot;
}

double MaxAbs(const Eigen::MatrixXd& m) { return m.cwiseAbs().maxCoeff(); }

double JointDiff(const Joints& a, const Joints& b) {
  double d = 0;
  for (int i = 0; i < kNumJoints; ++i) d = std::max(d, std::abs(a[i] - b[i]));
  return d;
}

bool Contains(const std::vector<Joints>& v, const Joints& q, double tol) {
  for (const Joints& s : v) {
    if (JointDiff(s, q) < tol) return true;
  }
  return false;
}

Eigen::Matrix3d RandomRotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0, 1);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

Eigen::Isometry3d RandomTool(std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-0.3, 0.3);
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = RandomRotation(rng);
  X.translation() = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return X;
}

Joints RandomJoints(std::mt19937& rng, const Kr210Parameters& p) {
  Joints q;
  for (int i = 0; i < kNumJoints; ++i) {
    std::uniform_real_distribution<double> u(p.limits[i].lower_rad,
                                             p.limits[i].upper_rad);
    q[i] = u(rng);
  }
  return q;
}

void ExpectPoseNear(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b,
                    double tol) {
  EXPECT_LT((a.translation() - b.translation()).norm(), tol);
  EXPECT_LT(MaxAbs(a.linear() - b.linear()), tol);
}

TEST(Kr210ParametersTest, DefaultsAreTheDocumentedKr210R2700) {
  const Kr210Parameters p;
  EXPECT_DOUBLE_EQ(p.d1_m, 0.675);
  EXPECT_DOUBLE_EQ(p.a1_m, 0.350);
  EXPECT_DOUBLE_EQ(p.a2_m, 1.150);
  EXPECT_DOUBLE_EQ(p.a3_m, -0.041);
  EXPECT_DOUBLE_EQ(p.d4_m, 1.200);
  EXPECT_DOUBLE_EQ(p.d6_m, 0.215);
  // Nominal reach a1 + a2 + d4 is the "2700" in the name.
  EXPECT_NEAR(p.a1_m + p.a2_m + p.d4_m, 2.700, 1e-12);
  EXPECT_NEAR(p.limits[1].lower_rad, -140 * kDeg, 1e-12);
  EXPECT_NEAR(p.limits[1].upper_rad, -5 * kDeg, 1e-12);
  EXPECT_NEAR(p.limits[3].upper_rad, 350 * kDeg, 1e-12);
  EXPECT_NEAR(p.limits[5].max_speed_rad_s, 219 * kDeg, 1e-12);
}

TEST(Kr210ParametersTest, CreateRejectsBadParameters) {
  Kr210Parameters p;
  p.a2_m = 0;
  EXPECT_EQ(Kr210Kinematics::Create(p).status().code(),
            absl::StatusCode::kInvalidArgument);
  p = Kr210Parameters();
  p.limits[2].lower_rad = p.limits[2].upper_rad;
  absl::Status s = Kr210Kinematics::Create(p).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("A3"));
  p = Kr210Parameters();
  p.limits[4].max_speed_rad_s = 0;
  EXPECT_THAT(Kr210Kinematics::Create(p).status().message(), HasSubstr("A5"));
  p = Kr210Parameters();
  p.d6_m = std::nan("");
  EXPECT_FALSE(Kr210Kinematics::Create(p).ok());
}

TEST(Kr210ForwardTest, ZeroPose) {
  // All zero: every link along base X, forearm 41 mm below the A2/A3 line.
  const Kr210Kinematics robot = MakeRobot();
  absl::StatusOr<Eigen::Isometry3d> X = robot.Forward({0, 0, 0, 0, 0, 0});
  ASSERT_TRUE(X.ok()) << X.status();
  // x = a1 + a2 + d4 + d6 = 0.35 + 1.15 + 1.2 + 0.215; z = d1 + a3.
  EXPECT_LT((X->translation() - Eigen::Vector3d(2.915, 0, 0.634)).norm(),
            1e-12);
  EXPECT_LT(MaxAbs(X->linear() - Eigen::Matrix3d::Identity()), 1e-12);
}

TEST(Kr210ForwardTest, HomePose) {
  // (0, -90, 90, 0, 0, 0): upper arm up, forearm forward.
  // x = a1 + d4 + d6 = 1.765, z = d1 + a2 + a3 = 1.784.
  const Kr210Kinematics robot = MakeRobot();
  absl::StatusOr<Eigen::Isometry3d> X = robot.Forward(HomeJoints());
  ASSERT_TRUE(X.ok());
  EXPECT_LT((X->translation() - Eigen::Vector3d(1.765, 0, 1.784)).norm(),
            1e-12);
  EXPECT_LT(MaxAbs(X->linear() - Eigen::Matrix3d::Identity()), 1e-12);
}

TEST(Kr210ForwardTest, CandlePose) {
  // (0, -90, 0, 0, 0, 0): arm straight up; the A3-A4 offset a3 along link-3
  // Z, which now points to -X, moves the wrist to x = a1 - a3 = 0.391.
  const Kr210Kinematics robot = MakeRobot();
  absl::StatusOr<Eigen::Isometry3d> X =
      robot.Forward({0, -90 * kDeg, 0, 0, 0, 0});
  ASSERT_TRUE(X.ok());
  EXPECT_LT((X->translation() - Eigen::Vector3d(0.391, 0, 3.24)).norm(), 1e-12);
  // Flange X (tool direction) points up.
  EXPECT_LT((X->linear().col(0) - Eigen::Vector3d::UnitZ()).norm(), 1e-12);
}

TEST(Kr210ForwardTest, KukaJointSigns) {
  const Kr210Kinematics robot = MakeRobot();
  // A1 = +90 deg turns the arm clockwise seen from above: to -Y.
  Joints q = HomeJoints();
  q[0] = 90 * kDeg;
  absl::StatusOr<Eigen::Isometry3d> X = robot.Forward(q);
  ASSERT_TRUE(X.ok());
  EXPECT_LT((X->translation() - Eigen::Vector3d(0, -1.765, 1.784)).norm(),
            1e-12);
  EXPECT_LT((X->linear().col(0) - Eigen::Vector3d(0, -1, 0)).norm(), 1e-12);
  // A5 = +90 deg at home points the flange down (the usual "tool down").
  q = HomeJoints();
  q[4] = 90 * kDeg;
  X = robot.Forward(q);
  ASSERT_TRUE(X.ok());
  EXPECT_LT((X->translation() - Eigen::Vector3d(1.55, 0, 1.784 - 0.215)).norm(),
            1e-12);
  EXPECT_LT((X->linear().col(0) - Eigen::Vector3d(0, 0, -1)).norm(), 1e-12);
  // A2 = -45 deg from home (upper arm leaning forward) lowers A3.
  q = HomeJoints();
  q[1] = -45 * kDeg;
  X = robot.Forward(q);
  ASSERT_TRUE(X.ok());
  const double c = std::cos(45 * kDeg);
  // Upper arm at 45 deg, forearm at A2 + A3 = +45 deg (pointing down-forward).
  const Eigen::Vector3d p_a3(0.35 + 1.15 * c, 0, 0.675 + 1.15 * c);
  const Eigen::Vector3d along(c, 0, -c), offset(c, 0, c);  // link-3 X, Z
  EXPECT_LT((X->translation() - (p_a3 + 1.415 * along - 0.041 * offset)).norm(),
            1e-12);
}

TEST(Kr210ForwardTest, ToolTransformAndFrames) {
  const Kr210Kinematics robot = MakeRobot();
  Eigen::Isometry3d X_flange_tool = Eigen::Isometry3d::Identity();
  X_flange_tool.translation() = Eigen::Vector3d(0.1, 0.02, 0.3);
  X_flange_tool.linear() =
      Eigen::AngleAxisd(0.5, Eigen::Vector3d::UnitY()).toRotationMatrix();
  absl::StatusOr<Eigen::Isometry3d> X =
      robot.Forward(HomeJoints(), X_flange_tool);
  ASSERT_TRUE(X.ok());
  // At home the flange frame is the base frame shifted: tool point adds.
  EXPECT_LT((X->translation() - Eigen::Vector3d(1.865, 0.02, 2.084)).norm(),
            1e-12);

  absl::StatusOr<LinkFrames> f = robot.Frames(HomeJoints());
  ASSERT_TRUE(f.ok());
  const Eigen::Vector3d expected[kNumJoints] = {
      {0, 0, 0.675},    {0.35, 0, 0.675}, {0.35, 0, 1.825},
      {0.35, 0, 1.784}, {1.55, 0, 1.784}, {1.765, 0, 1.784}};
  for (int i = 0; i < kNumJoints; ++i) {
    EXPECT_LT((f->X_base_link[i].translation() - expected[i]).norm(), 1e-12)
        << "link " << i + 1;
  }
}

TEST(Kr210ForwardTest, RejectsNonFiniteJoints) {
  const Kr210Kinematics robot = MakeRobot();
  absl::Status s = robot.Forward({0, -1, 1, std::nan(""), 0, 0}).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(), HasSubstr("A4 is not finite"));
}

TEST(Kr210InverseTest, RoundTripOverRandomConfigurations) {
  const Kr210Kinematics robot = MakeRobot();
  std::mt19937 rng(20240521);
  int checked = 0, total_solutions = 0, max_solutions = 0;
  double worst_pos = 0, worst_rot = 0, worst_joint = 0;
  while (checked < 1500) {
    const Joints q = RandomJoints(rng, robot.parameters());
    const Eigen::Isometry3d X_flange_tool =
        checked % 2 ? RandomTool(rng) : Eigen::Isometry3d::Identity();
    // Stay clear of the wrist and shoulder singularities, where the
    // original A4 / A1 is not recoverable.
    const LinkFrames f = *robot.Frames(q);
    const Eigen::Vector3d p_wc = f.X_base_link[4].translation();
    if (std::abs(q[4]) < 1e-3 || p_wc.head<2>().norm() < 1e-3) continue;
    ++checked;

    const Eigen::Isometry3d X_base_tool = *robot.Forward(q, X_flange_tool);
    IkOptions options;
    options.X_flange_tool = X_flange_tool;
    absl::StatusOr<IkSolutions> ik = robot.Inverse(X_base_tool, options);
    ASSERT_TRUE(ik.ok()) << ik.status();
    EXPECT_FALSE(ik->wrist_singular);
    EXPECT_FALSE(ik->shoulder_singular);
    total_solutions += ik->solutions.size();
    max_solutions = std::max<int>(max_solutions, ik->solutions.size());
    double nearest = 1e9;
    for (const Joints& s : ik->solutions) {
      EXPECT_TRUE(robot.CheckJointLimits(s).ok());
      const Eigen::Isometry3d X = *robot.Forward(s, X_flange_tool);
      worst_pos = std::max(
          worst_pos, (X.translation() - X_base_tool.translation()).norm());
      worst_rot =
          std::max(worst_rot, MaxAbs(X.linear() - X_base_tool.linear()));
      nearest = std::min(nearest, JointDiff(s, q));
    }
    worst_joint = std::max(worst_joint, nearest);
    ASSERT_LT(nearest, 1e-8)
        << "original configuration not among the " << ik->solutions.size()
        << " solutions, sample " << checked;
    // No duplicates.
    for (size_t a = 0; a < ik->solutions.size(); ++a) {
      for (size_t b = a + 1; b < ik->solutions.size(); ++b) {
        EXPECT_GT(JointDiff(ik->solutions[a], ik->solutions[b]), 1e-9);
      }
    }
  }
  EXPECT_LT(worst_pos, 1e-9);
  EXPECT_LT(worst_rot, 1e-9);
  // 8 branches x (A4, A6 each with 1-2 turns) x (A1 with 1-2 turns).
  EXPECT_LE(max_solutions, 64);
  std::printf(
      "round trip: %d poses, mean %.1f solutions (max %d), worst "
      "%.2e m, %.2e rad, original recovered to %.2e rad\n",
      checked, static_cast<double>(total_solutions) / checked, max_solutions,
      worst_pos, worst_rot, worst_joint);
}

TEST(Kr210InverseTest, AtMostEightBranchesPlusMultiTurnCopies) {
  // A4 = 20 and A6 = 40 deg have a 360 deg copy within +-350 deg; A1 = 178
  // deg has one within +-185 deg (-182).
  const Kr210Kinematics robot = MakeRobot();
  const Joints q = {178 * kDeg, -60 * kDeg, 80 * kDeg,
                    20 * kDeg,  50 * kDeg,  40 * kDeg};
  absl::StatusOr<IkSolutions> ik = robot.Inverse(*robot.Forward(q));
  ASSERT_TRUE(ik.ok()) << ik.status();
  EXPECT_TRUE(Contains(ik->solutions, q, 1e-9));
  Joints turned = q;
  turned[0] -= 2 * kPi;
  turned[3] -= 2 * kPi;
  turned[5] -= 2 * kPi;
  EXPECT_TRUE(Contains(ik->solutions, turned, 1e-9));
  // The wrist flip: A4 + 180, -A5, A6 - 180.
  const Joints flip = {q[0], q[1], q[2], q[3] + kPi, -q[4], q[5] - kPi};
  EXPECT_TRUE(Contains(ik->solutions, flip, 1e-9));
  // Folding every angle into [-180, 180) leaves at most 8 branches.
  std::set<std::array<long, kNumJoints>> branches;
  for (const Joints& s : ik->solutions) {
    std::array<long, kNumJoints> key;
    for (int i = 0; i < kNumJoints; ++i) {
      key[i] = std::lround(std::remainder(s[i], 2 * kPi) * 1e6);
    }
    branches.insert(key);
  }
  EXPECT_LE(branches.size(), 8u);
  EXPECT_GE(branches.size(), 2u);
  std::printf("A1 = 178 deg pose: %zu solutions in %zu branches\n",
              ik->solutions.size(), branches.size());
}

TEST(Kr210InverseTest, EightBranchesWithoutJointLimits) {
  // With every limit opened to [-180, 180] deg each geometric branch has
  // exactly one representative: a generic pose has exactly 8 solutions.
  Kr210Parameters p;
  for (JointLimit& l : p.limits) {
    l.lower_rad = -kPi;
    l.upper_rad = kPi;
  }
  absl::StatusOr<Kr210Kinematics> robot = Kr210Kinematics::Create(p);
  ASSERT_TRUE(robot.ok());
  std::mt19937 rng(99);
  int eight = 0;
  for (int trial = 0; trial < 200; ++trial) {
    const Joints q = RandomJoints(rng, p);
    const Eigen::Isometry3d X = *robot->Forward(q);
    absl::StatusOr<IkSolutions> ik = robot->Inverse(X);
    ASSERT_TRUE(ik.ok()) << ik.status();
    // The back-shoulder branches exist only if the wrist centre, mirrored
    // through the A1 axis, is within reach of the A2 axis (its distance
    // -r - a1 forward, h up): 8 solutions then, else 4.
    const Eigen::Vector3d p_wc = robot->Frames(q)->X_base_link[4].translation();
    const double back_distance =
        std::hypot(p_wc.head<2>().norm() + p.a1_m, p_wc.z() - p.d1_m);
    const double reach = p.a2_m + std::hypot(p.d4_m, p.a3_m);
    if (std::abs(back_distance - reach) < 1e-6) continue;  // borderline
    const size_t expected = back_distance < reach ? 8 : 4;
    eight += expected == 8;
    ASSERT_EQ(ik->solutions.size(), expected) << "trial " << trial;
    EXPECT_TRUE(Contains(ik->solutions, q, 1e-8));
    int a5_positive = 0;
    for (const Joints& s : ik->solutions) {
      ExpectPoseNear(*robot->Forward(s), X, 1e-9);
      a5_positive += s[4] > 0;
    }
    EXPECT_EQ(a5_positive, static_cast<int>(expected / 2));  // wrist flips
  }
  EXPECT_GT(eight, 20);  // both cases are exercised
}

TEST(Kr210InverseTest, StretchedArmAtTheReachBoundary) {
  // A3 = -atan(0.041 / 1.2): forearm and upper arm in line, the wrist centre
  // exactly on the reach sphere; rounding may put it a hair outside.
  const Kr210Kinematics robot = MakeRobot();
  const Joints q = {0.3, -0.5, -std::atan2(0.041, 1.2), 0.4, 0.6, -0.2};
  const Eigen::Isometry3d X = *robot.Forward(q);
  absl::StatusOr<IkSolutions> ik = robot.Inverse(X);
  ASSERT_TRUE(ik.ok()) << ik.status();
  EXPECT_TRUE(Contains(ik->solutions, q, 1e-6));
  for (const Joints& s : ik->solutions) {
    ExpectPoseNear(*robot.Forward(s), X, 1e-9);
  }
  // 1 mm further out is out of reach by 1 mm.
  Eigen::Isometry3d X_far = X;
  const LinkFrames f = *robot.Frames(q);
  const Eigen::Vector3d radial =
      (f.X_base_link[4].translation() - f.X_base_link[1].translation())
          .normalized();
  X_far.translation() += 0.001 * radial;
  absl::Status s = robot.Inverse(X_far).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kOutOfRange);
  EXPECT_THAT(s.message(), HasSubstr("0.0010 m beyond the reach sphere"));
}

TEST(Kr210InverseTest, SortedNearestToReferenceAndNearestSelection) {
  const Kr210Kinematics robot = MakeRobot();
  const Joints q = {-40 * kDeg,  -70 * kDeg, 100 * kDeg,
                    -150 * kDeg, 30 * kDeg,  200 * kDeg};
  const Eigen::Isometry3d X = *robot.Forward(q);

  Joints current = q;
  for (double& v : current) v += 0.05;
  absl::StatusOr<Joints> best = robot.InverseNearest(X, current);
  ASSERT_TRUE(best.ok()) << best.status();
  EXPECT_LT(JointDiff(*best, q), 1e-9);

  IkOptions options;
  options.reference = current;
  absl::StatusOr<IkSolutions> ik = robot.Inverse(X, options);
  ASSERT_TRUE(ik.ok());
  ASSERT_GE(ik->solutions.size(), 2u);
  EXPECT_LT(JointDiff(ik->solutions.front(), q), 1e-9);
  for (size_t k = 1; k < ik->solutions.size(); ++k) {
    EXPECT_LE(WeightedJointDistance(ik->solutions[k - 1], current),
              WeightedJointDistance(ik->solutions[k], current));
  }

  // Starting near the flipped wrist picks the flipped wrist.
  const Joints flip = {q[0], q[1], q[2], q[3] + kPi, -q[4], q[5] - kPi};
  ASSERT_TRUE(Contains(ik->solutions, flip, 1e-9));
  Joints near_flip = flip;
  near_flip[1] += 0.02;
  best = robot.InverseNearest(X, near_flip);
  ASSERT_TRUE(best.ok());
  EXPECT_LT(JointDiff(*best, flip), 1e-9);
}

TEST(Kr210NearestTest, WeightsChangeTheChoice) {
  const std::vector<Joints> candidates = {{1.0, 0, 0, 0, 0, 0},
                                          {0, 0, 0, 1.5, 0, 0}};
  const Joints current = {0, 0, 0, 0, 0, 0};
  absl::StatusOr<Joints> a = Nearest(candidates, current);
  ASSERT_TRUE(a.ok());
  EXPECT_EQ((*a)[0], 1.0);  // 1.0 < 1.5
  // A1 moves are expensive (heavy axis): weight 4 makes it 2.0 > 1.5.
  absl::StatusOr<Joints> b = Nearest(candidates, current, {4, 1, 1, 1, 1, 1});
  ASSERT_TRUE(b.ok());
  EXPECT_EQ((*b)[3], 1.5);
  EXPECT_NEAR(WeightedJointDistance(candidates[0], current, {4, 1, 1, 1, 1, 1}),
              2.0, 1e-15);
  EXPECT_EQ(Nearest({}, current).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(Nearest(candidates, current, {1, -1, 1, 1, 1, 1}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(Kr210InverseTest, OutOfReachSaysByHowMuch) {
  // Flange at (4, 0, 1), tool direction +X: wrist centre (3.785, 0, 1).
  // Front: D = |(3.785 - 0.35, 1 - 0.675)| = 3.45034; reach a2 + |(d4, a3)|
  // = 1.15 + 1.20070 = 2.35070: 1.0996 m beyond.
  const Kr210Kinematics robot = MakeRobot();
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = Eigen::Vector3d(4, 0, 1);
  absl::Status s = robot.Inverse(X).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kOutOfRange);
  EXPECT_THAT(s.message(), HasSubstr("out of reach"));
  EXPECT_THAT(s.message(), HasSubstr("1.0996 m beyond the reach sphere"));
  EXPECT_THAT(s.message(), HasSubstr("radius 2.3507 m"));
  EXPECT_EQ(robot.CheckReachable(X).code(), absl::StatusCode::kOutOfRange);
  X.translation() = Eigen::Vector3d(1.765, 0, 1.784);
  EXPECT_TRUE(robot.CheckReachable(X).ok());
}

TEST(Kr210InverseTest, JointLimitErrorNamesJointAndAmount) {
  // Wrist centre (2.0, 0, -0.5), low in front: the only reachable shoulder
  // branch is front (back needs D = 2.627 > 2.3507). Law of cosines, elbow
  // up: A2 = 4.229 deg, 9.229 deg above A2's upper limit -5 deg (elbow down
  // needs A2 = 66.7 deg).
  const Kr210Kinematics robot = MakeRobot();
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = Eigen::Vector3d(2.215, 0, -0.5);
  absl::Status s = robot.Inverse(X).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kOutOfRange);
  EXPECT_THAT(s.message(), HasSubstr("no IK solution within the joint limits"));
  EXPECT_THAT(s.message(), HasSubstr("elbow up"));
  EXPECT_THAT(s.message(),
              HasSubstr("A2 = 4.23 deg is 9.23 deg above its upper limit "
                        "-5.00 deg"));
}

TEST(Kr210InverseTest, WristSingularKeepsCurrentA4) {
  const Kr210Kinematics robot = MakeRobot();
  // A5 = 0: only A4 + A6 = 0.9 rad matters.
  const Joints q = {0.2, -1.2, 1.4, 0.7, 0.0, 0.2};
  const Eigen::Isometry3d X = *robot.Forward(q);
  Joints current = q;
  current[3] = 0.3;
  current[5] = 0.1;
  IkOptions options;
  options.reference = current;
  absl::StatusOr<IkSolutions> ik = robot.Inverse(X, options);
  ASSERT_TRUE(ik.ok()) << ik.status();
  EXPECT_TRUE(ik->wrist_singular);
  const Joints expected = {0.2, -1.2, 1.4, 0.3, 0.0, 0.6};
  EXPECT_LT(JointDiff(ik->solutions.front(), expected), 1e-9);
  for (const Joints& s : ik->solutions) {
    // A4 untouched (its 360 deg copy aside).
    EXPECT_NEAR(std::remainder(s[3] - 0.3, 2 * kPi), 0, 1e-12);
    ExpectPoseNear(*robot.Forward(s), X, 1e-9);
  }
  absl::StatusOr<Joints> best = robot.InverseNearest(X, current);
  ASSERT_TRUE(best.ok());
  EXPECT_LT(JointDiff(*best, expected), 1e-9);

  // Home itself is wrist singular; without a reference A4 = 0.
  absl::StatusOr<IkSolutions> home =
      robot.Inverse(*robot.Forward(HomeJoints()));
  ASSERT_TRUE(home.ok());
  EXPECT_TRUE(home->wrist_singular);
  EXPECT_TRUE(Contains(home->solutions, HomeJoints(), 1e-9));
}

TEST(Kr210InverseTest, NearlyWristSingularSnapsWithinTolerance) {
  const Kr210Kinematics robot = MakeRobot();
  const Joints q = {0.2, -1.2, 1.4, 0.7, 1e-8, 0.2};
  const Eigen::Isometry3d X = *robot.Forward(q);
  IkOptions options;
  options.reference = q;
  absl::StatusOr<IkSolutions> ik = robot.Inverse(X, options);
  ASSERT_TRUE(ik.ok());
  EXPECT_TRUE(ik->wrist_singular);
  EXPECT_LT(JointDiff(ik->solutions.front(), q), 1e-7);
  ExpectPoseNear(*robot.Forward(ik->solutions.front()), X, 1e-7);

  // With the tolerance at 0 the exact decomposition is used instead.
  options.wrist_singularity_tolerance_rad = 0;
  ik = robot.Inverse(X, options);
  ASSERT_TRUE(ik.ok());
  EXPECT_FALSE(ik->wrist_singular);
  for (const Joints& s : ik->solutions) {
    ExpectPoseNear(*robot.Forward(s), X, 1e-9);
  }
}

TEST(Kr210InverseTest, ShoulderSingularTakesCurrentA1) {
  // Wrist centre on the A1 axis at height 2.5 m (reached leaning back over
  // the A1 axis: s = -a1 = -0.35, h = 1.825).
  const Kr210Kinematics robot = MakeRobot();
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() =
      Eigen::AngleAxisd(-0.4, Eigen::Vector3d::UnitY()).toRotationMatrix();
  X.translation() = Eigen::Vector3d(0, 0, 2.5) + 0.215 * X.linear().col(0);
  Joints current = {0.4, -1.0, 0.5, 0.1, 0.5, 0};
  IkOptions options;
  options.reference = current;
  absl::StatusOr<IkSolutions> ik = robot.Inverse(X, options);
  ASSERT_TRUE(ik.ok()) << ik.status();
  EXPECT_TRUE(ik->shoulder_singular);
  for (const Joints& s : ik->solutions) {
    const double d = std::remainder(s[0] - 0.4, kPi);  // A1 or A1 +- 180
    EXPECT_NEAR(d, 0, 1e-12);
    ExpectPoseNear(*robot.Forward(s), X, 1e-9);
  }
  EXPECT_TRUE(std::any_of(ik->solutions.begin(), ik->solutions.end(),
                          [](const Joints& s) { return s[0] == 0.4; }));
}

TEST(Kr210InverseTest, RejectsMalformedTargets) {
  const Kr210Kinematics robot = MakeRobot();
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translation() = Eigen::Vector3d(1.765, 0, 1.784);
  X.linear()(0, 1) = 0.03;
  absl::Status s = robot.Inverse(X).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message(),
              HasSubstr("X_base_tool: rotation is not orthonormal"));
  X.linear() = Eigen::Matrix3d::Identity();
  X.translation().x() = std::nan("");
  EXPECT_EQ(robot.Inverse(X).status().code(),
            absl::StatusCode::kInvalidArgument);
  X.translation().x() = 1.765;
  IkOptions options;
  options.reference = Joints{0, 0, std::nan(""), 0, 0, 0};
  EXPECT_THAT(robot.Inverse(X, options).status().message(),
              HasSubstr("reference joints: joint A3 is not finite"));
}

TEST(Kr210JacobianTest, MatchesFiniteDifferencesOfForward) {
  const Kr210Kinematics robot = MakeRobot();
  std::mt19937 rng(7);
  const double h = 1e-6;
  for (int trial = 0; trial < 50; ++trial) {
    const Joints q = RandomJoints(rng, robot.parameters());
    const Eigen::Isometry3d X_flange_tool = RandomTool(rng);
    absl::StatusOr<Jacobian> J = robot.GeometricJacobian(q, X_flange_tool);
    ASSERT_TRUE(J.ok());
    Jacobian J_fd;
    for (int i = 0; i < kNumJoints; ++i) {
      Joints qp = q, qm = q;
      qp[i] += h;
      qm[i] -= h;
      const Eigen::Isometry3d Xp = *robot.Forward(qp, X_flange_tool);
      const Eigen::Isometry3d Xm = *robot.Forward(qm, X_flange_tool);
      J_fd.block<3, 1>(0, i) = (Xp.translation() - Xm.translation()) / (2 * h);
      const Eigen::AngleAxisd w(Xp.linear() * Xm.linear().transpose());
      J_fd.block<3, 1>(3, i) = w.angle() * w.axis() / (2 * h);
    }
    EXPECT_LT(MaxAbs(*J - J_fd), 1e-6) << "trial " << trial;
  }
  // Hand check at home: A1 (axis -Z) moves the flange (1.765, 0, 1.784) at
  // -1.765 m/s along Y per rad/s; A6 (axis -X through the flange) moves it
  // not at all.
  absl::StatusOr<Jacobian> J = robot.GeometricJacobian(HomeJoints());
  ASSERT_TRUE(J.ok());
  Eigen::Matrix<double, 6, 1> a1_column;
  a1_column << 0, -1.765, 0, 0, 0, -1;
  EXPECT_LT((J->col(0) - a1_column).norm(), 1e-12);
  EXPECT_LT(J->col(5).head<3>().norm(), 1e-12);
  EXPECT_LT((J->col(5).tail<3>() - Eigen::Vector3d(-1, 0, 0)).norm(), 1e-12);
}

TEST(Kr210LimitsTest, MinimumMotionTimeAndLimitCheck) {
  const Kr210Kinematics robot = MakeRobot();
  const Joints from = HomeJoints();
  Joints to = from;
  to[0] += 123 * kDeg;  // 1 s at 123 deg/s
  to[5] -= 438 * kDeg;  // 2 s at 219 deg/s
  absl::StatusOr<double> t = robot.MinimumMotionTime(from, to);
  ASSERT_TRUE(t.ok());
  EXPECT_NEAR(*t, 2.0, 1e-12);

  EXPECT_TRUE(robot.CheckJointLimits(HomeJoints()).ok());
  absl::Status s = robot.CheckJointLimits({0, 0, 0, 0, 130 * kDeg, 0});
  EXPECT_EQ(s.code(), absl::StatusCode::kOutOfRange);
  EXPECT_THAT(s.message(),
              HasSubstr("A2 = 0.000 deg is 5.000 deg outside [-140.0, -5.0]"));
  EXPECT_THAT(s.message(), HasSubstr("A5 = 130.000 deg is 5.000 deg outside"));
}

}  // namespace
}  // namespace visforce::kinematics
