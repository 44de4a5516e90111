#include "libs/metrology/dwell.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_format.h"

namespace visforce::metrology {

absl::Status CheckNoiseCorrelation(const NoiseCorrelation& c) {
  if (!(c.fraction >= 0 && c.fraction < 1)) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "fraction = %g: must be in [0, 1)", c.fraction));
  }
  if (!(c.time_s >= 0 && c.time_s <= 10)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("time_s = %g: must be in [0, 10] s", c.time_s));
  }
  return absl::OkStatus();
}

namespace {

// e^(-dt/tau), or 0 when there is no correlation to speak of.
double Phi(const NoiseCorrelation& c, double dt_s) {
  if (c.fraction <= 0 || c.time_s <= 0 || !(dt_s > 0)) return 0;
  return std::exp(-dt_s / c.time_s);
}

}  // namespace

double MeanVarianceFactor(const NoiseCorrelation& c, double dt_s, int n) {
  const double phi = Phi(c, dt_s);
  if (phi <= 0 || n < 2) return 1;
  // sum_{k=1}^{n-1} (1 - k/n) phi^k in closed form.
  const double sum = phi / (1 - phi) -
                     phi * (1 - std::pow(phi, n)) / (n * (1 - phi) * (1 - phi));
  return (1 - c.fraction) + c.fraction * (1 + 2 * sum);
}

double LongRunVarianceFactor(const NoiseCorrelation& c, double dt_s) {
  const double phi = Phi(c, dt_s);
  if (phi <= 0) return 1;
  return (1 - c.fraction) + c.fraction * (1 + phi) / (1 - phi);
}

absl::Status CheckDwellOptions(const DwellOptions& o) {
  const auto bad = [](absl::string_view field, double value,
                      absl::string_view need) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s = %g: must be %s", field, value, need));
  };
  if (!(o.dwell_s > 0) || !std::isfinite(o.dwell_s)) {
    return bad("dwell_s", o.dwell_s, "> 0");
  }
  if (!(o.radius_m > 0) || !std::isfinite(o.radius_m)) {
    return bad("radius_m", o.radius_m, "> 0");
  }
  if (o.blocks < 2 || o.blocks > 100) {
    return bad("blocks", o.blocks, "in [2, 100]");
  }
  if (!(o.noise_sigmas >= 0) || !std::isfinite(o.noise_sigmas)) {
    return bad("noise_sigmas", o.noise_sigmas, ">= 0");
  }
  if (!(o.max_gap_s > 0) || !std::isfinite(o.max_gap_s)) {
    return bad("max_gap_s", o.max_gap_s, "> 0");
  }
  if (o.min_samples < o.blocks) {
    return bad("min_samples", o.min_samples, ">= blocks");
  }
  return absl::OkStatus();
}

void DwellDetector::RequireTravelFrom(const Eigen::Vector3d& p,
                                      double min_travel_m) {
  travel_from_ = p;
  min_travel_m_ = min_travel_m;
}

void DwellDetector::Restart() {
  window_.clear();
  run_start_s_.reset();
}

bool DwellDetector::Add(const ProbeTip& tip) {
  if (settled_) return true;
  const Eigen::Vector3d p = Position(tip);
  if (travel_from_.has_value()) {
    if ((p - *travel_from_).norm() <= min_travel_m_) return false;
    travel_from_.reset();
  }
  if (!first_time_s_.has_value()) first_time_s_ = tip.time_s;
  if (!window_.empty() &&
      tip.time_s - window_.back().time_s > options_.max_gap_s) {
    Restart();
  }
  if (!run_start_s_.has_value()) run_start_s_ = tip.time_s;
  window_.push_back(tip);
  while (window_.front().time_s < tip.time_s - options_.dwell_s) {
    window_.pop_front();
  }
  if (tip.time_s - *run_start_s_ < options_.dwell_s ||
      static_cast<int>(window_.size()) < options_.min_samples) {
    return false;
  }
  const Stillness s = Judge();
  if (!std::isfinite(s.drift_m)) return false;
  if (!best_.has_value() || s.excess_m() < best_->excess_m()) best_ = s;
  if (s.drift_m <= s.allowance_m) {
    settled_ = true;
    last_ = s;
  }
  return settled_;
}

// A tip farther from its block's mean than this many times the median
// distance is a jump, not the tracker's noise (Gaussian noise, even all
// along one axis, passes 8 median distances once in ~10^7 frames).
constexpr double kJumpOverMedian = 8;

Stillness DwellDetector::Judge() const {
  const int k = options_.blocks;
  const double t0 = window_.back().time_s - options_.dwell_s;
  const double block_s = options_.dwell_s / k;
  std::vector<Eigen::Vector3d> sum(k, Eigen::Vector3d::Zero());
  std::vector<int> count(k, 0);
  Eigen::Vector3d total = Eigen::Vector3d::Zero();
  std::vector<int> block_of;
  block_of.reserve(window_.size());
  for (const ProbeTip& tip : window_) {
    const int b = std::clamp(
        static_cast<int>(std::floor((tip.time_s - t0) / block_s)), 0, k - 1);
    block_of.push_back(b);
    sum[b] += Position(tip);
    ++count[b];
    total += Position(tip);
  }
  Stillness s;
  s.drift_m = std::numeric_limits<double>::infinity();
  for (int c : count) {
    if (c < 2) return s;  // a block too thin to judge
  }
  const int n = static_cast<int>(window_.size());
  const Eigen::Vector3d mean = total / n;
  // The tracker's scatter about the block means, robust to a jump: a tip
  // far beyond the median scatter (the probe still at the previous point
  // when the window opened) is not noise, so it does not widen the
  // allowance; it stays in its block's mean, where the drift shows it.
  std::vector<double> distance(n);
  for (int i = 0; i < n; ++i) {
    const int b = block_of[i];
    distance[i] = (Position(window_[i]) - sum[b] / count[b]).norm();
  }
  std::vector<double> sorted = distance;
  std::nth_element(sorted.begin(), sorted.begin() + n / 2, sorted.end());
  const double jump = kJumpOverMedian * sorted[n / 2];
  double within = 0;  // sum of |p - block mean|^2 over the tips that are noise
  int noise_tips = 0;
  for (int i = 0; i < n; ++i) {
    if (distance[i] <= jump) {
      within += distance[i] * distance[i];
      ++noise_tips;
    }
  }
  double drift = 0;
  for (int b = 0; b < k; ++b) {
    drift = std::max(drift, (sum[b] / count[b] - mean).norm());
  }
  const double trace_within = within / std::max(1, noise_tips - k);
  s.drift_m = drift;
  s.noise_m = std::sqrt(trace_within / (static_cast<double>(n) / k));
  s.allowance_m = options_.radius_m + options_.noise_sigmas * s.noise_m;
  return s;
}

PointEstimate EstimatePoint(const std::vector<Eigen::Vector3d>& points,
                            int blocks, const NoiseCorrelation& correlation,
                            double dt_s) {
  PointEstimate e;
  const int n = static_cast<int>(points.size());
  e.samples = n;
  if (n == 0) return e;
  for (const Eigen::Vector3d& p : points) e.mean += p;
  e.mean /= n;
  double squared = 0;
  for (const Eigen::Vector3d& p : points) {
    const Eigen::Vector3d d = p - e.mean;
    e.sample_covariance += d * d.transpose();
    squared += d.squaredNorm();
  }
  e.spread_rms_m = std::sqrt(squared / n);
  if (n < 2) return e;
  e.sample_covariance /= n - 1;
  const Eigen::Matrix3d white = e.sample_covariance / n;
  e.covariance = white;
  if (white.trace() <= 0) return e;
  // The correlation model (when there is one); n - F stays at least 1 (a
  // window far shorter than the correlation time says little about its
  // own variance). The window's own scatter estimates the noise with about
  // (n - 1) / F degrees of freedom; nu / (nu - 2) turns the estimated
  // variance into the predictive one (a Student-t's), so a window that
  // happened to look quiet does not claim a tight point.
  const double F = MeanVarianceFactor(correlation, dt_s, n);
  if (F > 1) {
    const double nu = (n - 1) / F;
    e.correlation_factor = std::max(
        1.0, F * (n - 1) / std::max(1.0, n - F) * (nu > 4 ? nu / (nu - 2) : 2.0));
  }
  e.covariance = e.correlation_factor * white;
  if (blocks < 2 || n < 2 * blocks) return e;
  Eigen::Matrix3d batch = Eigen::Matrix3d::Zero();
  for (int b = 0; b < blocks; ++b) {
    const int begin = b * n / blocks;
    const int end = (b + 1) * n / blocks;
    Eigen::Vector3d m = Eigen::Vector3d::Zero();
    for (int i = begin; i < end; ++i) m += points[i];
    const Eigen::Vector3d d = m / (end - begin) - e.mean;
    batch += d * d.transpose();
  }
  batch /= blocks * (blocks - 1.0);
  e.correlation_factor =
      std::max(e.correlation_factor, batch.trace() / white.trace());
  e.covariance = e.correlation_factor * white;
  return e;
}

}  // namespace visforce::metrology
