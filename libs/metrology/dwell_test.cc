#include "libs/metrology/dwell.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

namespace visforce::metrology {
namespace {

using ::testing::HasSubstr;

constexpr double kMm = 1e-3;
constexpr double kRate = 240;

ProbeTip Tip(int64_t frame, const Eigen::Vector3d& p) {
  ProbeTip t;
  t.frame = frame;
  t.time_s = 50 + frame / kRate;
  t.p_world_tip = p;
  t.p_body_tip = p + Eigen::Vector3d(1, 1, 1);
  return t;
}

// Tracker-like noise: 1 mm per frame along a depth axis, 0.2 mm across.
class Noise {
 public:
  explicit Noise(uint32_t seed) : rng_(seed) {}
  Eigen::Vector3d operator()() {
    return Eigen::Vector3d(0.2 * kMm * n_(rng_), 0.2 * kMm * n_(rng_),
                           1.0 * kMm * n_(rng_));
  }

 private:
  std::mt19937 rng_;
  std::normal_distribution<double> n_;
};

TEST(DwellDetectorTest, AStillTipInTrackerNoiseSettlesAfterTheDwell) {
  for (uint32_t seed = 1; seed <= 20; ++seed) {
    DwellDetector d({});
    Noise noise(seed);
    int64_t frame = 0;
    const Eigen::Vector3d p(0.5, 0.2, 1.1);
    while (!d.Add(Tip(frame, p + noise())) && frame < 10 * kRate) ++frame;
    // Single frames scatter five times the radius; the hand is still.
    EXPECT_TRUE(d.settled()) << seed;
    EXPECT_LT(frame, 1.5 * kRate) << seed;
    EXPECT_GE(frame, kRate);
    EXPECT_NEAR(d.window().size(), kRate + 1, 1);
    EXPECT_GT(d.last().noise_m, 0.05 * kMm);
    EXPECT_LE(d.last().drift_m, d.last().allowance_m);
  }
}

// The job's first hole of a set: metrology's stream opens with the probe
// still in the previous set's last hole, 0.65 m away, and the twin's hand
// moves it a frame later. That one tip inflated the within-block scatter it
// was judged by (to ~8 mm a block mean), so the window passed with it and
// its mean was 2.7 mm off. A jump is not noise: the window settles only
// once the tip has left it, and the point is where the hand holds it.
TEST(DwellDetectorTest, ATipFromThePreviousHoleIsNotAveragedIn) {
  for (uint32_t seed = 1; seed <= 20; ++seed) {
    DwellDetector d({});
    Noise noise(seed);
    const Eigen::Vector3d previous(0.1, 0.7, 0.9), p(0.5, 0.2, 1.1);
    EXPECT_FALSE(d.Add(Tip(0, previous + noise())));
    int64_t frame = 1;
    while (!d.Add(Tip(frame, p + noise())) && frame < 10 * kRate) ++frame;
    ASSERT_TRUE(d.settled()) << seed;
    for (const ProbeTip& tip : d.window()) {
      EXPECT_LT((tip.p_world_tip - p).norm(), 10 * kMm) << seed;
    }
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const ProbeTip& tip : d.window()) mean += tip.p_world_tip;
    mean /= d.window().size();
    EXPECT_LT((mean - p).norm(), 0.3 * kMm) << seed;
  }
}

TEST(DwellDetectorTest, ADriftingTipNeverSettlesAndTheBestIsKept) {
  DwellDetector d({});
  Noise noise(3);
  for (int64_t frame = 0; frame < 10 * kRate; ++frame) {
    // 4 mm/s: 3.6 mm between the first and last block of a 1 s window.
    const Eigen::Vector3d p(4 * kMm * frame / kRate, 0, 0);
    EXPECT_FALSE(d.Add(Tip(frame, p + noise())));
  }
  ASSERT_TRUE(d.best().has_value());
  EXPECT_NEAR(d.best()->drift_m, 1.8 * kMm, 0.2 * kMm);
  // Single frames scatter 1 mm along depth: a block mean 0.2 mm, and the
  // drift a 1 s window can tell from that is ~1 mm.
  EXPECT_NEAR(d.best()->noise_m, 0.21 * kMm, 0.03 * kMm);
  EXPECT_GT(d.best()->excess_m(), 0.5 * kMm);
}

TEST(DwellDetectorTest, TheHandSettlingIntoTheHoleIsWaitedFor) {
  DwellDetector d({});
  Noise noise(4);
  int64_t frame = 0;
  const Eigen::Vector3d start(3 * kMm, -2 * kMm, 0);
  while (frame < 10 * kRate) {
    const double t = frame / kRate;
    if (d.Add(Tip(frame, start * std::exp(-t / 0.3) + noise()))) break;
    ++frame;
  }
  ASSERT_TRUE(d.settled());
  // 3.6 mm decaying with 0.3 s: a window that starts during the decay
  // drifts more than the radius and the tracker's noise allow.
  EXPECT_GT(frame / kRate, 1.1);
  EXPECT_LT(frame / kRate, 2.6);
}

TEST(DwellDetectorTest, AGapOrAnUntrackedFrameStartsTheWindowAgain) {
  for (const bool gap : {true, false}) {
    DwellDetector d({});
    Noise noise(5);
    int64_t frame = 0;
    for (; frame < 0.6 * kRate; ++frame) d.Add(Tip(frame, noise()));
    if (gap) {
      frame += 0.1 * kRate;  // 100 ms without frames
    } else {
      d.Restart();  // an invalid frame
    }
    const int64_t restart = frame;
    while (!d.Add(Tip(frame, noise())) && frame < 10 * kRate) ++frame;
    EXPECT_GE(frame - restart, kRate) << gap;
    EXPECT_LT(frame - restart, 1.5 * kRate) << gap;
  }
}

TEST(DwellDetectorTest, TheTipMustLeaveThePreviousPointFirst) {
  DwellDetector d({});
  Noise noise(6);
  const Eigen::Vector3d previous(0.1, 0.1, 0.1);
  d.RequireTravelFrom(previous, 10 * kMm);
  int64_t frame = 0;
  for (; frame < 3 * kRate; ++frame) {
    EXPECT_FALSE(d.Add(Tip(frame, previous + noise())));
  }
  EXPECT_FALSE(d.travelled());
  EXPECT_FALSE(d.first_time_s().has_value());
  const Eigen::Vector3d next = previous + Eigen::Vector3d(0.13, 0, 0);
  const int64_t moved = frame;
  while (!d.Add(Tip(frame, next + noise())) && frame < 10 * kRate) ++frame;
  EXPECT_TRUE(d.travelled());
  EXPECT_NEAR(frame - moved, kRate, 0.3 * kRate);
  EXPECT_NEAR(*d.first_time_s(), 50 + moved / kRate, 1e-9);
}

TEST(DwellDetectorTest, JudgesInTheReferenceBodyWhenAsked) {
  DwellOptions o;
  o.in_body = true;
  DwellDetector d(o);
  Noise noise(7);
  int64_t frame = 0;
  for (; frame < 3 * kRate; ++frame) {
    ProbeTip t = Tip(frame, Eigen::Vector3d(0.05 * frame / kRate, 0, 0));
    t.p_body_tip = Eigen::Vector3d(0.2, 0.3, 0.4) + noise();  // moves with it
    if (d.Add(t)) break;
  }
  EXPECT_TRUE(d.settled());
}

TEST(DwellOptionsTest, Checked) {
  EXPECT_TRUE(CheckDwellOptions({}).ok());
  DwellOptions o;
  o.radius_m = 0;
  EXPECT_THAT(std::string(CheckDwellOptions(o).message()), HasSubstr("radius_m"));
  o = {};
  o.blocks = 1;
  EXPECT_EQ(CheckDwellOptions(o).code(), absl::StatusCode::kInvalidArgument);
  o = {};
  o.dwell_s = -1;
  EXPECT_THAT(std::string(CheckDwellOptions(o).message()), HasSubstr("dwell_s"));
}

// The uncertainty of the mean against the truth, over many windows: white
// noise and noise correlated over ~0.1 s (an AR(1) at 240 Hz, rho 0.9).
double Coverage(double rho, bool inflate, double* mean_factor) {
  std::mt19937 rng(11);
  std::normal_distribution<double> n;
  int inside = 0;
  const int trials = 400;
  *mean_factor = 0;
  for (int trial = 0; trial < trials; ++trial) {
    std::vector<Eigen::Vector3d> points;
    Eigen::Vector3d e(n(rng), n(rng), n(rng));
    for (int i = 0; i < 240; ++i) {
      e = rho * e + std::sqrt(1 - rho * rho) *
                        Eigen::Vector3d(n(rng), n(rng), n(rng));
      points.push_back(kMm * e);
    }
    const PointEstimate p = EstimatePoint(points, 10);
    *mean_factor += p.correlation_factor / trials;
    const Eigen::Matrix3d cov =
        inflate ? p.covariance : Eigen::Matrix3d(p.sample_covariance / p.samples);
    bool ok = true;
    for (int axis = 0; axis < 3; ++axis) {
      ok &= std::abs(p.mean[axis]) <= 3 * std::sqrt(cov(axis, axis));
    }
    inside += ok;
  }
  return static_cast<double>(inside) / trials;
}

TEST(EstimatePointTest, TheReportedUncertaintyCoversTheTruth) {
  double factor = 0;
  // White: S / n is right, the inflation stays near 1.
  EXPECT_GT(Coverage(0, true, &factor), 0.98);
  EXPECT_LT(factor, 1.5);
  // Correlated: S / n alone is far too small; the batch means see most of
  // it (ten blocks of 0.1 s: the inflation is itself uncertain).
  EXPECT_LT(Coverage(0.9, false, &factor), 0.3);
  EXPECT_GT(Coverage(0.9, true, &factor), 0.9);
  EXPECT_GT(factor, 10);
}

TEST(EstimatePointTest, MeanSpreadAndCount) {
  const std::vector<Eigen::Vector3d> points = {
      {0, 0, 0}, {2e-3, 0, 0}, {0, 2e-3, 0}, {2e-3, 2e-3, 0}};
  const PointEstimate p = EstimatePoint(points, 10);
  EXPECT_TRUE(p.mean.isApprox(Eigen::Vector3d(1e-3, 1e-3, 0)));
  EXPECT_NEAR(p.spread_rms_m, std::sqrt(2) * 1e-3, 1e-12);
  EXPECT_EQ(p.samples, 4);
  EXPECT_NEAR(p.sample_covariance(0, 0), 4e-6 / 3, 1e-15);
  EXPECT_NEAR(p.covariance(0, 0), 4e-6 / 3 / 4, 1e-15);  // too few to batch
  EXPECT_EQ(p.correlation_factor, 1);
}

// The closed form against the sum it stands for, and against a simulated
// tracker: white noise plus 30% of its variance AR(1) over 0.2 s at 240 Hz.
TEST(NoiseCorrelationTest, MeanVarianceFactorIsTheVarianceOfTheMean) {
  const NoiseCorrelation c{0.3, 0.2};
  const double dt = 1 / 240.0;
  const int n = 240;
  const double phi = std::exp(-dt / c.time_s);
  double sum = 0;
  for (int k = 1; k < n; ++k) sum += (1 - static_cast<double>(k) / n) * std::pow(phi, k);
  const double F = MeanVarianceFactor(c, dt, n);
  EXPECT_NEAR(F, 0.7 + 0.3 * (1 + 2 * sum), 1e-9);
  EXPECT_NEAR(F, 23.8, 0.1);
  EXPECT_EQ(MeanVarianceFactor({}, dt, n), 1);
  EXPECT_NEAR(LongRunVarianceFactor(c, dt), 0.7 + 0.3 * (1 + phi) / (1 - phi),
              1e-9);
  EXPECT_LT(F, LongRunVarianceFactor(c, dt));

  std::mt19937 rng(7);
  std::normal_distribution<double> g(0, 1);
  const int trials = 4000;
  double var_mean = 0;
  for (int t = 0; t < trials; ++t) {
    double ar = g(rng), mean = 0;  // stationary start
    for (int i = 0; i < n; ++i) {
      if (i > 0) ar = phi * ar + std::sqrt(1 - phi * phi) * g(rng);
      mean += (std::sqrt(0.7) * g(rng) + std::sqrt(0.3) * ar) / n;
    }
    var_mean += mean * mean / trials;
  }
  EXPECT_NEAR(var_mean / (1.0 / n), F, 0.08 * F);
  EXPECT_FALSE(CheckNoiseCorrelation({1.0, 0.2}).ok());
  EXPECT_FALSE(CheckNoiseCorrelation({0.3, -1}).ok());
  EXPECT_TRUE(CheckNoiseCorrelation(c).ok());
}

// One-second windows of that tracker: the batch means (blocks of 0.1 s)
// see little of a 0.2 s correlation and claim means 3x too tight; with the
// correlation model 99% of the means lie within 3 sigma per axis.
TEST(NoiseCorrelationTest, EstimatePointCoversTheTruthWithTheModel) {
  const NoiseCorrelation c{0.3, 0.2};
  const double dt = 1 / 240.0, phi = std::exp(-dt / c.time_s);
  const int n = 240, trials = 1000;
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0, 1);
  int covered_model = 0, covered_batch = 0;
  for (int t = 0; t < trials; ++t) {
    std::vector<Eigen::Vector3d> points(n);
    Eigen::Vector3d ar(g(rng), g(rng), g(rng));
    for (int i = 0; i < n; ++i) {
      for (int a = 0; a < 3; ++a) {
        if (i > 0) ar[a] = phi * ar[a] + std::sqrt(1 - phi * phi) * g(rng);
        points[i][a] = 1e-3 * (std::sqrt(0.7) * g(rng) + std::sqrt(0.3) * ar[a]);
      }
    }
    const PointEstimate model = EstimatePoint(points, 10, c, dt);
    const PointEstimate batch = EstimatePoint(points, 10);
    bool in_model = true, in_batch = true;
    for (int a = 0; a < 3; ++a) {
      in_model &= std::abs(model.mean[a]) <= 3 * std::sqrt(model.covariance(a, a));
      in_batch &= std::abs(batch.mean[a]) <= 3 * std::sqrt(batch.covariance(a, a));
    }
    covered_model += in_model;
    covered_batch += in_batch;
  }
  EXPECT_GE(covered_model, 0.99 * trials);
  EXPECT_LT(covered_batch, 0.95 * trials);
}

}  // namespace
}  // namespace visforce::metrology
