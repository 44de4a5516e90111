#include "libs/kinematics/kr210.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "libs/geometry/transform.h"

namespace visforce::kinematics {
namespace {

using geometry::Joints;
using geometry::kNumJoints;

constexpr double kTwoPi = 2 * kPi;
constexpr double kRadToDeg = 180.0 / kPi;
// A joint this little beyond a limit (rounding at a limit) is clamped onto
// the limit instead of being rejected.
constexpr double kLimitSlackRad = 1e-9;
// Solutions closer than this (max over joints) are the same solution, e.g.
// the two elbow branches with the arm fully stretched.
constexpr double kDuplicateRad = 1e-9;
// Slack on the law-of-cosines argument: |c| up to 1 + this is clamped to 1.
constexpr double kCosineSlack = 1e-12;

Eigen::Matrix3d Rx(double t) {
  return Eigen::AngleAxisd(t, Eigen::Vector3d::UnitX()).toRotationMatrix();
}
Eigen::Matrix3d Ry(double t) {
  return Eigen::AngleAxisd(t, Eigen::Vector3d::UnitY()).toRotationMatrix();
}
Eigen::Matrix3d Rz(double t) {
  return Eigen::AngleAxisd(t, Eigen::Vector3d::UnitZ()).toRotationMatrix();
}

// Into [-pi, pi).
double Wrap(double t) { return t - kTwoPi * std::floor((t + kPi) / kTwoPi); }

std::string JointName(int i) { return absl::StrCat("A", i + 1); }

absl::Status CheckFinite(const Joints& q, const char* what) {
  for (int i = 0; i < kNumJoints; ++i) {
    if (!std::isfinite(q[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat(what, ": joint ", JointName(i), " is not finite"));
    }
  }
  return absl::OkStatus();
}

// The FK chain, unchecked.
LinkFrames ComputeFrames(const Kr210Parameters& p, const Joints& q) {
  LinkFrames f;
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.translate(Eigen::Vector3d(0, 0, p.d1_m)).rotate(Rz(-q[0]));
  f.X_base_link[0] = X;
  X.translate(Eigen::Vector3d(p.a1_m, 0, 0)).rotate(Ry(q[1]));
  f.X_base_link[1] = X;
  X.translate(Eigen::Vector3d(p.a2_m, 0, 0)).rotate(Ry(q[2]));
  f.X_base_link[2] = X;
  X.translate(Eigen::Vector3d(0, 0, p.a3_m)).rotate(Rx(-q[3]));
  f.X_base_link[3] = X;
  X.translate(Eigen::Vector3d(p.d4_m, 0, 0)).rotate(Ry(q[4]));
  f.X_base_link[4] = X;
  X.translate(Eigen::Vector3d(p.d6_m, 0, 0)).rotate(Rx(-q[5]));
  f.X_base_link[5] = X;
  return f;
}

// Joint axes in their own link frames (KUKA signs).
const std::array<Eigen::Vector3d, kNumJoints>& LocalAxes() {
  static const std::array<Eigen::Vector3d, kNumJoints> axes = {
      Eigen::Vector3d(0, 0, -1), Eigen::Vector3d(0, 1, 0),
      Eigen::Vector3d(0, 1, 0),  Eigen::Vector3d(-1, 0, 0),
      Eigen::Vector3d(0, 1, 0),  Eigen::Vector3d(-1, 0, 0)};
  return axes;
}

// How far `t` (or its nearest 2*pi equivalent for a multi-turn-capable
// range) lies outside [lo, hi]; 0 inside. *nearest gets that equivalent.
double Violation(double t, const JointLimit& l, double* nearest) {
  double best = std::numeric_limits<double>::infinity();
  const double w = Wrap(t);
  for (int k = -3; k <= 3; ++k) {
    const double v = w + kTwoPi * k;
    const double d = v < l.lower_rad   ? l.lower_rad - v
                     : v > l.upper_rad ? v - l.upper_rad
                                       : 0.0;
    if (d < best) {
      best = d;
      *nearest = v;
    }
  }
  return best;
}

// All v = t + 2*pi*k within [lo, hi] (values a hair outside are clamped).
std::vector<double> Equivalents(double t, const JointLimit& l) {
  std::vector<double> out;
  const double w = Wrap(t);
  const int k_lo =
      static_cast<int>(std::ceil((l.lower_rad - kLimitSlackRad - w) / kTwoPi));
  const int k_hi =
      static_cast<int>(std::floor((l.upper_rad + kLimitSlackRad - w) / kTwoPi));
  for (int k = k_lo; k <= k_hi; ++k) {
    out.push_back(std::clamp(w + kTwoPi * k, l.lower_rad, l.upper_rad));
  }
  return out;
}

struct Candidate {
  Joints q;
  std::string label;  // branch, for error messages
};

struct ReachMiss {
  double excess_m;  // > 0
  bool beyond;      // outside the outer sphere (else inside the inner one)
  Eigen::Vector3d p_base_a2;
};

}  // namespace

Joints HomeJoints() { return {0, -kPi / 2, kPi / 2, 0, 0, 0}; }

absl::StatusOr<Kr210Kinematics> Kr210Kinematics::Create(
    const Kr210Parameters& p) {
  const std::pair<const char*, double> lengths[] = {
      {"d1", p.d1_m}, {"a1", p.a1_m}, {"a2", p.a2_m},
      {"a3", p.a3_m}, {"d4", p.d4_m}, {"d6", p.d6_m}};
  for (const auto& [name, v] : lengths) {
    if (!std::isfinite(v)) {
      return absl::InvalidArgumentError(
          absl::StrCat("Kr210Parameters: ", name, " is not finite"));
    }
  }
  if (p.a2_m <= 0 || p.d4_m <= 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "Kr210Parameters: a2 (%g m) and d4 (%g m) must be positive", p.a2_m,
        p.d4_m));
  }
  if (p.d6_m < 0) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "Kr210Parameters: d6 (%g m) must not be negative", p.d6_m));
  }
  for (int i = 0; i < kNumJoints; ++i) {
    const JointLimit& l = p.limits[i];
    if (!std::isfinite(l.lower_rad) || !std::isfinite(l.upper_rad) ||
        !(l.lower_rad < l.upper_rad)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "Kr210Parameters: %s limits [%g, %g] rad are not a finite, "
          "non-empty interval",
          JointName(i), l.lower_rad, l.upper_rad));
    }
    if (!std::isfinite(l.max_speed_rad_s) || l.max_speed_rad_s <= 0) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "Kr210Parameters: %s max speed %g rad/s must be positive",
          JointName(i), l.max_speed_rad_s));
    }
  }
  return Kr210Kinematics(p);
}

absl::StatusOr<Eigen::Isometry3d> Kr210Kinematics::Forward(
    const Joints& q, const Eigen::Isometry3d& X_flange_tool) const {
  if (absl::Status s = CheckFinite(q, "Forward"); !s.ok()) return s;
  if (absl::Status s = geometry::CheckTransform(X_flange_tool, "X_flange_tool");
      !s.ok()) {
    return s;
  }
  return ComputeFrames(p_, q).X_base_link[5] * X_flange_tool;
}

absl::StatusOr<LinkFrames> Kr210Kinematics::Frames(const Joints& q) const {
  if (absl::Status s = CheckFinite(q, "Frames"); !s.ok()) return s;
  return ComputeFrames(p_, q);
}

absl::Status Kr210Kinematics::CheckJointLimits(const Joints& q) const {
  if (absl::Status s = CheckFinite(q, "CheckJointLimits"); !s.ok()) return s;
  std::vector<std::string> bad;
  for (int i = 0; i < kNumJoints; ++i) {
    const JointLimit& l = p_.limits[i];
    if (q[i] < l.lower_rad - kLimitSlackRad ||
        q[i] > l.upper_rad + kLimitSlackRad) {
      const double by =
          q[i] < l.lower_rad ? l.lower_rad - q[i] : q[i] - l.upper_rad;
      bad.push_back(
          absl::StrFormat("%s = %.3f deg is %.3f deg outside [%.1f, %.1f] deg",
                          JointName(i), q[i] * kRadToDeg, by * kRadToDeg,
                          l.lower_rad * kRadToDeg, l.upper_rad * kRadToDeg));
    }
  }
  if (bad.empty()) return absl::OkStatus();
  return absl::OutOfRangeError(
      absl::StrCat("joint limits: ", absl::StrJoin(bad, "; ")));
}

absl::StatusOr<IkSolutions> Kr210Kinematics::Inverse(
    const Eigen::Isometry3d& X_base_tool, const IkOptions& options) const {
  if (absl::Status s = geometry::CheckTransform(X_base_tool, "X_base_tool");
      !s.ok()) {
    return s;
  }
  if (absl::Status s =
          geometry::CheckTransform(options.X_flange_tool, "X_flange_tool");
      !s.ok()) {
    return s;
  }
  if (options.reference.has_value()) {
    if (absl::Status s = CheckFinite(*options.reference, "reference joints");
        !s.ok()) {
      return s;
    }
  }
  if (!(options.wrist_singularity_tolerance_rad >= 0) ||
      !(options.shoulder_singularity_tolerance_m >= 0)) {
    return absl::InvalidArgumentError(
        "IkOptions: singularity tolerances must be non-negative");
  }
  const Joints ref = options.reference.value_or(Joints{0, 0, 0, 0, 0, 0});

  const Eigen::Isometry3d X_base_flange =
      X_base_tool * options.X_flange_tool.inverse();
  const Eigen::Matrix3d R = X_base_flange.linear();
  const Eigen::Vector3d p_wc = X_base_flange.translation() - p_.d6_m * R.col(0);

  IkSolutions result;

  // Shoulder: A1 points link-1 X at the wrist centre (front) or away (back).
  // Internally q1 = -A1 is the rotation about +Z.
  const double r = std::hypot(p_wc.x(), p_wc.y());
  double q1_front;
  if (r < options.shoulder_singularity_tolerance_m) {
    result.shoulder_singular = true;
    q1_front = -ref[0];
  } else {
    q1_front = std::atan2(p_wc.y(), p_wc.x());
  }

  // Elbow: the wrist centre seen from A3 is (d4, a3) in link-3 X/Z, i.e.
  // length L3 at angle beta below the link-3 X axis.
  const double L3 = std::hypot(p_.d4_m, p_.a3_m);
  const double beta = std::atan2(-p_.a3_m, p_.d4_m);
  const double outer = p_.a2_m + L3;
  const double inner = std::abs(p_.a2_m - L3);

  std::vector<Candidate> candidates;
  std::vector<ReachMiss> misses;
  for (int back = 0; back < 2; ++back) {
    const double q1 = q1_front + (back ? kPi : 0.0);
    const double c1 = std::cos(q1), s1 = std::sin(q1);
    // Wrist centre in the arm plane relative to A2: s forward, h up.
    const double s = c1 * p_wc.x() + s1 * p_wc.y() - p_.a1_m;
    const double h = p_wc.z() - p_.d1_m;
    const double D = std::hypot(s, h);
    double c = (D * D - p_.a2_m * p_.a2_m - L3 * L3) / (2 * p_.a2_m * L3);
    if (c > 1 + kCosineSlack || c < -1 - kCosineSlack) {
      misses.push_back({D > outer ? D - outer : inner - D, D > outer,
                        Eigen::Vector3d(p_.a1_m * c1, p_.a1_m * s1, p_.d1_m)});
      continue;
    }
    c = std::clamp(c, -1.0, 1.0);
    // Angles measured like A2: (x, z) = L (cos t, -sin t), so that the
    // rotations about +Y simply add.
    const double psi = std::atan2(-h, s);
    for (int down = 0; down < 2; ++down) {
      const double gamma = (down ? -1.0 : 1.0) * std::acos(c);
      const double a2 = psi - std::atan2(L3 * std::sin(gamma),
                                         p_.a2_m + L3 * std::cos(gamma));
      const double a3 = gamma - beta;
      const Eigen::Matrix3d R03 = Rz(q1) * Ry(a2 + a3);
      // Wrist: R36 = Rx(t4) Ry(A5) Rx(t6) with t4 = -A4, t6 = -A6.
      const Eigen::Matrix3d M = R03.transpose() * R;
      const double sb = std::hypot(M(1, 0), M(2, 0));
      const double b = std::atan2(sb, M(0, 0));
      const std::string arm =
          absl::StrCat(back ? "shoulder back" : "shoulder front",
                       down ? ", elbow down" : ", elbow up");
      const double tol = options.wrist_singularity_tolerance_rad;
      if (b <= tol) {
        // A4 and A6 aligned: only t4 + t6 is defined; keep A4 where it is.
        result.wrist_singular = true;
        const double sum = std::atan2(M(2, 1), M(1, 1));
        const double t4 = -ref[3];
        candidates.push_back(
            {{-q1, a2, a3, ref[3], 0.0, -(sum - t4)}, arm + ", A5 = 0"});
      } else if (kPi - b <= tol) {
        // A5 = 180 deg (beyond the stock limits): Rx(t4) Ry(pi) Rx(t6) =
        // Ry(pi) Rx(t6 - t4).
        result.wrist_singular = true;
        const Eigen::Matrix3d N = Ry(kPi).transpose() * M;
        const double diff = std::atan2(N(2, 1), N(1, 1));
        const double t4 = -ref[3];
        candidates.push_back(
            {{-q1, a2, a3, ref[3], kPi, -(diff + t4)}, arm + ", A5 = 180"});
      } else {
        // Column 0 of M fixes t4 and A5; t6 then comes from what is left,
        // Rx(t6) = Ry(A5)^T Rx(t4)^T M, which keeps the pose exact to
        // rounding even with A5 close to 0 (where t4 alone is ill-defined).
        const double t4 = std::atan2(M(1, 0), -M(2, 0));
        for (int flip = 0; flip < 2; ++flip) {
          const double t4f = flip ? t4 + kPi : t4;
          const double b_f = flip ? -b : b;
          const Eigen::Matrix3d N =
              Ry(b_f).transpose() * Rx(t4f).transpose() * M;
          const double t6 = std::atan2(N(2, 1), N(1, 1));
          candidates.push_back({{-q1, a2, a3, -t4f, b_f, -t6},
                                arm + (flip ? ", A5 < 0" : ", A5 > 0")});
        }
      }
    }
  }

  if (candidates.empty()) {
    const ReachMiss& m =
        *std::min_element(misses.begin(), misses.end(),
                          [](const ReachMiss& x, const ReachMiss& y) {
                            return x.excess_m < y.excess_m;
                          });
    const std::string where =
        m.beyond ? absl::StrFormat(
                       "%.4f m beyond the reach sphere (radius "
                       "%.4f m about A2 at (%.3f, %.3f, %.3f) m)",
                       m.excess_m, outer, m.p_base_a2.x(), m.p_base_a2.y(),
                       m.p_base_a2.z())
                 : absl::StrFormat(
                       "%.4f m inside the unreachable inner sphere (radius "
                       "%.4f m about A2 at (%.3f, %.3f, %.3f) m)",
                       m.excess_m, inner, m.p_base_a2.x(), m.p_base_a2.y(),
                       m.p_base_a2.z());
    return absl::OutOfRangeError(absl::StrFormat(
        "target out of reach: wrist centre (%.4f, %.4f, %.4f) m is %s",
        p_wc.x(), p_wc.y(), p_wc.z(), where));
  }

  // Multi-turn equivalents within the limits; remember the candidate that
  // misses the limits by the least for the error message.
  double best_violation = std::numeric_limits<double>::infinity();
  std::string best_message;
  for (const Candidate& cand : candidates) {
    std::array<std::vector<double>, kNumJoints> values;
    double total = 0;
    std::vector<std::string> bad;
    for (int i = 0; i < kNumJoints; ++i) {
      values[i] = Equivalents(cand.q[i], p_.limits[i]);
      if (values[i].empty()) {
        double v = 0;
        const double d = Violation(cand.q[i], p_.limits[i], &v);
        total += d;
        const JointLimit& l = p_.limits[i];
        bad.push_back(absl::StrFormat(
            "%s = %.2f deg is %.2f deg %s its %s limit %.2f deg", JointName(i),
            v * kRadToDeg, d * kRadToDeg, v < l.lower_rad ? "below" : "above",
            v < l.lower_rad ? "lower" : "upper",
            (v < l.lower_rad ? l.lower_rad : l.upper_rad) * kRadToDeg));
      }
    }
    if (!bad.empty()) {
      if (total < best_violation) {
        best_violation = total;
        best_message = absl::StrCat(cand.label, ": ", absl::StrJoin(bad, ", "));
      }
      continue;
    }
    // Cartesian product of the per-joint equivalents.
    std::array<size_t, kNumJoints> idx{};
    while (true) {
      Joints q;
      for (int i = 0; i < kNumJoints; ++i) q[i] = values[i][idx[i]];
      const bool duplicate =
          std::any_of(result.solutions.begin(), result.solutions.end(),
                      [&q](const Joints& o) {
                        for (int i = 0; i < kNumJoints; ++i) {
                          if (std::abs(o[i] - q[i]) > kDuplicateRad)
                            return false;
                        }
                        return true;
                      });
      if (!duplicate) result.solutions.push_back(q);
      // Odometer increment over idx.
      int i = kNumJoints - 1;
      for (; i >= 0; --i) {
        if (++idx[i] < values[i].size()) break;
        idx[i] = 0;
      }
      if (i < 0) break;
    }
  }

  if (result.solutions.empty()) {
    return absl::OutOfRangeError(absl::StrCat(
        "no IK solution within the joint limits (", candidates.size(),
        " geometric branches); the closest is ", best_message));
  }
  if (options.reference.has_value()) {
    std::stable_sort(result.solutions.begin(), result.solutions.end(),
                     [&ref](const Joints& x, const Joints& y) {
                       return WeightedJointDistance(x, ref) <
                              WeightedJointDistance(y, ref);
                     });
  }
  return result;
}

absl::StatusOr<Joints> Kr210Kinematics::InverseNearest(
    const Eigen::Isometry3d& X_base_tool, const Joints& current,
    IkOptions options, const JointWeights& weights) const {
  options.reference = current;
  absl::StatusOr<IkSolutions> ik = Inverse(X_base_tool, options);
  if (!ik.ok()) return ik.status();
  return Nearest(ik->solutions, current, weights);
}

absl::Status Kr210Kinematics::CheckReachable(
    const Eigen::Isometry3d& X_base_tool, const IkOptions& options) const {
  return Inverse(X_base_tool, options).status();
}

absl::StatusOr<Jacobian> Kr210Kinematics::GeometricJacobian(
    const Joints& q, const Eigen::Isometry3d& X_flange_tool) const {
  if (absl::Status s = CheckFinite(q, "GeometricJacobian"); !s.ok()) return s;
  if (absl::Status s = geometry::CheckTransform(X_flange_tool, "X_flange_tool");
      !s.ok()) {
    return s;
  }
  const LinkFrames f = ComputeFrames(p_, q);
  const Eigen::Vector3d p_tool =
      (f.X_base_link[5] * X_flange_tool).translation();
  Jacobian J;
  for (int i = 0; i < kNumJoints; ++i) {
    const Eigen::Vector3d axis = f.X_base_link[i].linear() * LocalAxes()[i];
    const Eigen::Vector3d arm = p_tool - f.X_base_link[i].translation();
    J.block<3, 1>(0, i) = axis.cross(arm);
    J.block<3, 1>(3, i) = axis;
  }
  return J;
}

absl::StatusOr<double> Kr210Kinematics::MinimumMotionTime(
    const Joints& from, const Joints& to) const {
  if (absl::Status s = CheckFinite(from, "MinimumMotionTime from"); !s.ok()) {
    return s;
  }
  if (absl::Status s = CheckFinite(to, "MinimumMotionTime to"); !s.ok()) {
    return s;
  }
  double t = 0;
  for (int i = 0; i < kNumJoints; ++i) {
    t = std::max(t, std::abs(to[i] - from[i]) / p_.limits[i].max_speed_rad_s);
  }
  return t;
}

double WeightedJointDistance(const Joints& a, const Joints& b,
                             const JointWeights& weights) {
  double sum = 0;
  for (int i = 0; i < kNumJoints; ++i) {
    const double d = a[i] - b[i];
    sum += weights[i] * d * d;
  }
  return std::sqrt(sum);
}

absl::StatusOr<Joints> Nearest(const std::vector<Joints>& candidates,
                               const Joints& current,
                               const JointWeights& weights) {
  if (candidates.empty()) {
    return absl::InvalidArgumentError("Nearest: no candidate solutions");
  }
  for (int i = 0; i < kNumJoints; ++i) {
    if (!std::isfinite(weights[i]) || weights[i] < 0) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "Nearest: weight of %s (%g) must be finite and non-negative",
          JointName(i), weights[i]));
    }
  }
  if (absl::Status s = CheckFinite(current, "Nearest current"); !s.ok()) {
    return s;
  }
  size_t best = 0;
  double best_d = std::numeric_limits<double>::infinity();
  for (size_t k = 0; k < candidates.size(); ++k) {
    const double d = WeightedJointDistance(candidates[k], current, weights);
    if (d < best_d) {
      best_d = d;
      best = k;
    }
  }
  return candidates[best];
}

}  // namespace visforce::kinematics
