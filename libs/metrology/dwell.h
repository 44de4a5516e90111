// When is the probe tip still, and where is it then (MeasurePoint).
//
// Stillness. The tracker scatters a single frame's tip by up to a millimetre
// (the marker tree's orientation noise times the ~0.15 m shaft), so a radius
// of a few tenths of a millimetre cannot be asked of single frames. It is
// asked of the hand instead: the last `dwell_s` of tips is cut into
// `blocks` equal blocks of time, and the tip is still when every block mean
// lies within
//     radius_m + noise_sigmas * sigma_block
// of the window mean, where sigma_block = sqrt(trace(S_w) / n_block) is the
// tracker's noise on a block mean, S_w the covariance of the tips about
// their own block's mean (the within-block scatter, which the hand's drift
// barely reaches; a tip beyond 8 times the median distance from its block's
// mean is a jump, kept in the means but not counted as noise). The drift of
// a window is max_b |m_b - m|; the stillest
// window seen is kept for the operator ("the best was 0.8 mm").
//
// The window must be contiguous: a frame without a tip (the probe or the
// reference body not tracked) or a gap longer than max_gap_s restarts it,
// so a point is never averaged across an occlusion.
//
// Travel. Before a point after the first, the tip must first get farther
// than min_travel_m from the previous point (so the probe still resting in
// the last hole is not taken for the next one).
//
// Where. EstimatePoint averages the window: the mean, the sample scatter,
// and the covariance of the mean. The tracker's noise is not white over a
// second (the hand drifts, the tracker's errors correlate), so the white
// estimate S / n is inflated by the batch-means ratio
//     f = max(1, trace(C_bm) / trace(S / n)),
//     C_bm = sum_b (m_b - m)(m_b - m)^T / (K (K - 1)),
// the variance of the mean that the block means show. Block means cannot
// see a correlation longer than a block, and a second holds only a few
// correlation times of a tracker whose errors persist for a fifth of a
// second; when the tracker's correlation is known (NoiseCorrelation, from
// characterising it), the model's variance of the mean is used where it is
// the larger:
//     C_model = S (n - 1) / (n - F) * F / n,
// F = MeanVarianceFactor (the variance of the mean of n frames over that of
// n independent ones; (n - 1) / (n - F) undoes how much of the correlated
// variance the window's own mean hides from S), times nu / (nu - 2) for the
// nu = (n - 1) / F degrees of freedom S has (the predictive variance).
#ifndef VISFORCE_LIBS_METROLOGY_DWELL_H_
#define VISFORCE_LIBS_METROLOGY_DWELL_H_

#include <Eigen/Core>
#include <deque>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "libs/metrology/probe_samples.h"

namespace visforce::metrology {

// The tracker's noise on a body's position, frame to frame: white plus a
// `fraction` of its variance correlated over time as AR(1) with
// `time_s` (a frame dt later it keeps e^(-dt/time_s) of itself). Zero =
// white. The noise of a point computed from the body (the probe tip) has
// the same structure.
struct NoiseCorrelation {
  double fraction = 0;
  double time_s = 0;
};

// InvalidArgument naming the field: fraction in [0, 1), time_s in [0, 10].
absl::Status CheckNoiseCorrelation(const NoiseCorrelation& c);

// Var(mean of n consecutive frames dt_s apart) / (sigma^2 / n): 1 for white
// noise, (1 - f) + f (1 + 2 sum_k (1 - k/n) phi^k) with phi = e^(-dt/tau).
double MeanVarianceFactor(const NoiseCorrelation& c, double dt_s, int n);
// Its limit for n -> infinity, (1 - f) + f (1 + phi) / (1 - phi): what a
// long recording (a pivot session) loses to the correlation.
double LongRunVarianceFactor(const NoiseCorrelation& c, double dt_s);

struct DwellOptions {
  double dwell_s = 1.0;
  double radius_m = 0.2e-3;
  int blocks = 10;
  double noise_sigmas = 3.0;
  double max_gap_s = 0.05;
  // Tips in the window at least (else it is not judged).
  int min_samples = 20;
  // Judge (and travel) on the tip in the reference body rather than world.
  bool in_body = false;
};

// InvalidArgument naming the field: dwell_s > 0, radius_m > 0, blocks in
// [2, 100], noise_sigmas >= 0, max_gap_s > 0, min_samples >= blocks.
absl::Status CheckDwellOptions(const DwellOptions& options);

struct Stillness {
  double drift_m = 0;      // max |block mean - window mean|
  double allowance_m = 0;  // radius_m + noise_sigmas * sigma_block
  double noise_m = 0;      // sigma_block
  double excess_m() const { return drift_m - allowance_m; }
};

class DwellDetector {
 public:
  explicit DwellDetector(const DwellOptions& options) : options_(options) {}

  // The previous point (in the judged frame): tips count only once one is
  // farther than `min_travel_m` from it.
  void RequireTravelFrom(const Eigen::Vector3d& p, double min_travel_m);

  // Adds a tip; true once the last dwell_s are still (then window() holds
  // them). Further calls after that are ignored.
  bool Add(const ProbeTip& tip);
  // A frame without a tip: the window starts again.
  void Restart();

  bool settled() const { return settled_; }
  bool travelled() const { return !travel_from_.has_value(); }
  const std::deque<ProbeTip>& window() const { return window_; }
  // The stillest window judged so far (smallest excess), if any.
  const std::optional<Stillness>& best() const { return best_; }
  // The still window's judgement once settled.
  const Stillness& last() const { return last_; }
  // Time of the first tip added (after travel), for the dwell time.
  std::optional<double> first_time_s() const { return first_time_s_; }

 private:
  Eigen::Vector3d Position(const ProbeTip& tip) const {
    return options_.in_body ? tip.p_body_tip : tip.p_world_tip;
  }
  Stillness Judge() const;

  const DwellOptions options_;
  std::optional<Eigen::Vector3d> travel_from_;
  double min_travel_m_ = 0;
  std::deque<ProbeTip> window_;
  // Start of the contiguous run the window is in.
  std::optional<double> run_start_s_;
  std::optional<double> first_time_s_;
  std::optional<Stillness> best_;
  Stillness last_;
  bool settled_ = false;
};

struct PointEstimate {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  // Of the mean, m^2: the tracker's noise only (see the header comment).
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  // Of the samples about the mean, m^2.
  Eigen::Matrix3d sample_covariance = Eigen::Matrix3d::Zero();
  // sqrt(mean |p_i - mean|^2), m.
  double spread_rms_m = 0;
  int samples = 0;
  // Covariance / (S / n) >= 1: the batch-means inflation or, when larger,
  // the correlation model's.
  double correlation_factor = 1;
};

// The mean of `points` (time-ordered, cut into `blocks` equal runs of
// samples for the batch means; `dt_s` apart for the correlation model). At
// least 2 points per block; fewer give the white estimate alone (f = 1).
PointEstimate EstimatePoint(const std::vector<Eigen::Vector3d>& points,
                            int blocks,
                            const NoiseCorrelation& correlation = {},
                            double dt_s = 0);

}  // namespace visforce::metrology

#endif  // VISFORCE_LIBS_METROLOGY_DWELL_H_
