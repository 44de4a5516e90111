#include "libs/force/wrench_window.h"

#include "absl/strings/str_format.h"

namespace visforce::force {

absl::Status CheckStill(const WrenchStats& stats, double window_s,
                        const StillLimits& limits) {
  if (stats.force_stddev_n.maxCoeff() > limits.force_stddev_n ||
      stats.torque_stddev_nm.maxCoeff() > limits.torque_stddev_nm) {
    return absl::FailedPreconditionError(absl::StrFormat(
        "the sensor is not still (force stddev %.2f N, "
        "torque %.3f N·m over %.2f s; limits %.1f N, %.2f "
        "N·m); stop the robot and retry",
        stats.force_stddev_n.maxCoeff(), stats.torque_stddev_nm.maxCoeff(),
        window_s, limits.force_stddev_n, limits.torque_stddev_nm));
  }
  return absl::OkStatus();
}

const TimedWrench& WrenchWindow::Add(double receive_time_s,
                                     const geometry::Wrench& raw,
                                     uint32_t sequence, uint32_t status) {
  samples_.push_back(
      TimedWrench{++count_, receive_time_s, raw, sequence, status});
  while (samples_.front().receive_time_s < receive_time_s - capacity_s_) {
    samples_.pop_front();
  }
  return samples_.back();
}

const TimedWrench* WrenchWindow::Latest() const {
  return samples_.empty() ? nullptr : &samples_.back();
}

std::optional<double> WrenchWindow::LatestAge(double now_s) const {
  if (samples_.empty()) return std::nullopt;
  return now_s - samples_.back().receive_time_s;
}

std::optional<WrenchStats> WrenchWindow::Stats(double since_s) const {
  using Vector6d = Eigen::Matrix<double, 6, 1>;
  WrenchStats out;
  Vector6d sum = Vector6d::Zero();
  Vector6d sq = Vector6d::Zero();
  for (const TimedWrench& s : samples_) {
    if (s.receive_time_s < since_s) continue;
    Vector6d v;
    v << s.raw.force, s.raw.torque;
    sum += v;
    sq += v.cwiseProduct(v);
    ++out.samples;
    out.last = s;
  }
  if (out.samples == 0) return std::nullopt;
  const double n = out.samples;
  const Vector6d mean = sum / n;
  const Vector6d var = (sq / n - mean.cwiseProduct(mean)).cwiseMax(0.0);
  out.mean.force = mean.head<3>();
  out.mean.torque = mean.tail<3>();
  out.force_stddev_n = var.head<3>().cwiseSqrt();
  out.torque_stddev_nm = var.tail<3>().cwiseSqrt();
  return out;
}

uint64_t WrenchWindow::CountSince(double since_s) const {
  uint64_t n = 0;
  for (auto it = samples_.rbegin(); it != samples_.rend(); ++it) {
    if (it->receive_time_s < since_s) break;
    ++n;
  }
  return n;
}

void WrenchWindow::ForEachAfter(
    uint64_t after, absl::FunctionRef<void(const TimedWrench&)> f) const {
  for (const TimedWrench& s : samples_) {
    if (s.index > after) f(s);
  }
}

}  // namespace visforce::force
