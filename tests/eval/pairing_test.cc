// The one pairing rule (PairByTime) and the robust ATE against a position
// reference (RejectBlunders), and that `fullslam eval`'s library call and
// `run`'s (AteAgainstLog) give the same figures for one log.
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "fullslam/eval/metrics.h"
#include "fullslam/eval/run_metrics.h"
#include "fullslam/eval/trajectory_eval.h"

namespace fullslam {
namespace {

// Gaussian draws from the raw Mersenne Twister output (Box–Muller), the
// same on every standard library.
class Gaussian {
 public:
  explicit Gaussian(std::uint32_t seed) : engine_(seed) {}
  double operator()(double sigma) {
    const double u1 = (static_cast<double>(engine_()) + 0.5) / 4294967296.0;
    const double u2 = (static_cast<double>(engine_()) + 0.5) / 4294967296.0;
    return sigma * std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }

 private:
  std::mt19937 engine_;
};

// A lap of an ellipse, one sample per 0.2 s.
Eigen::Vector3d PathAt(double t) {
  return Eigen::Vector3d(60.0 * std::cos(0.01 * t), 35.0 * std::sin(0.01 * t), 0.0);
}

// `n` fixes of the path, rotated by 0.4 rad and shifted (the reference's
// frame), with isotropic Gaussian noise of `sigma` per axis.
std::vector<TimedPosition> Fixes(int n, double sigma, std::uint32_t seed) {
  Gaussian noise(seed);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  std::vector<TimedPosition> out;
  for (int i = 0; i < n; ++i) {
    const double t = 0.2 * i;
    const Eigen::Vector3d p = R * PathAt(t) + Eigen::Vector3d(12, -7, 0);
    out.push_back({t, p + Eigen::Vector3d(noise(sigma), noise(sigma), 0.0)});
  }
  return out;
}

std::vector<TimedPosition> Estimate(int n) {
  std::vector<TimedPosition> out;
  for (int i = 0; i < n; ++i) out.push_back({0.2 * i, PathAt(0.2 * i)});
  return out;
}

AteOptions Robust() {
  AteOptions o;
  o.rejection = RejectionOptions();
  return o;
}

TEST(PairByTime, NearestWithinMaxDtThenInterpolationWithinMaxGap) {
  const std::vector<double> estimate = {0.0, 1.0, 2.0, 5.0};
  // 0.004: nearest 0; 0.5: interpolated (0, 1); 1.995: nearest 2; 3.0 in a
  // 3 s gap: none; 6.0 after the end: none; −1 before the start: none.
  const std::vector<double> reference = {-1.0, 0.004, 0.5, 1.995, 3.0, 6.0};
  auto pairs = PairByTime(estimate, reference, PairingOptions{0.01, 1.0});
  ASSERT_TRUE(pairs.ok()) << pairs.status().ToString();
  ASSERT_EQ(pairs->size(), 3U);
  EXPECT_EQ((*pairs)[0].reference, 1U);
  EXPECT_EQ((*pairs)[0].before, 0U);
  EXPECT_EQ((*pairs)[0].after, 0U);
  EXPECT_EQ((*pairs)[0].weight, 0.0);
  EXPECT_EQ((*pairs)[1].reference, 2U);
  EXPECT_EQ((*pairs)[1].before, 0U);
  EXPECT_EQ((*pairs)[1].after, 1U);
  EXPECT_DOUBLE_EQ((*pairs)[1].weight, 0.5);
  EXPECT_EQ((*pairs)[2].reference, 3U);
  EXPECT_EQ((*pairs)[2].before, 2U);
  // A 3 s gap is bridged once max_gap allows it; max_gap 0 pairs only the
  // nearest (evo's rule).
  pairs = PairByTime(estimate, reference, PairingOptions{0.01, 3.0});
  ASSERT_TRUE(pairs.ok());
  EXPECT_EQ(pairs->size(), 4U);
  EXPECT_NEAR((*pairs)[3].weight, 1.0 / 3.0, 1e-15);
  pairs = PairByTime(estimate, reference, PairingOptions{0.01, 0.0});
  ASSERT_TRUE(pairs.ok());
  EXPECT_EQ(pairs->size(), 2U);
}

TEST(PairByTime, TiesAndRepeatedTimesGoToTheLaterSample) {
  // 0.5 is as near to 0 as to 1: the later. Two samples at 2: the second.
  auto pairs = PairByTime({0.0, 1.0, 2.0, 2.0, 3.0}, {0.5, 2.0, 2.0}, PairingOptions{0.5, 0.0});
  ASSERT_TRUE(pairs.ok());
  ASSERT_EQ(pairs->size(), 3U);
  EXPECT_EQ((*pairs)[0].before, 1U);
  EXPECT_EQ((*pairs)[1].before, 3U);
  EXPECT_EQ((*pairs)[2].before, 3U);  // A reference sample may repeat a time.
}

TEST(PairByTime, EmptyOneSampleAndBadInput) {
  const PairingOptions o;
  auto none = PairByTime({}, {1.0, 2.0}, o);
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
  none = PairByTime({1.0}, {}, o);
  ASSERT_TRUE(none.ok());
  EXPECT_TRUE(none->empty());
  auto one = PairByTime({1.0}, {1.0}, o);
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->size(), 1U);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  auto backwards = PairByTime({0.0, 2.0, 1.0}, {1.0}, o);
  ASSERT_FALSE(backwards.ok());
  EXPECT_NE(backwards.status().message().find("estimate sample 2: time goes backwards"),
            std::string::npos);
  auto not_finite = PairByTime({0.0}, {0.0, nan}, o);
  ASSERT_FALSE(not_finite.ok());
  EXPECT_NE(not_finite.status().message().find("reference sample 1"), std::string::npos);
  EXPECT_FALSE(PairByTime({0.0}, {0.0}, PairingOptions{-1.0, 1.0}).ok());
  EXPECT_FALSE(PairByTime({0.0}, {0.0}, PairingOptions{0.01, nan}).ok());
}

TEST(PairPositions, InterpolatesLinearlyBetweenTheSamplesAround) {
  const std::vector<TimedPosition> estimate = {{0.0, Eigen::Vector3d(0, 0, 0)},
                                               {1.0, Eigen::Vector3d(10, -2, 0)}};
  auto paired = PairPositions(estimate, {{0.25, Eigen::Vector3d(1, 1, 0)}}, PairingOptions());
  ASSERT_TRUE(paired.ok());
  ASSERT_EQ(paired->estimate.size(), 1U);
  EXPECT_TRUE(paired->estimate[0].isApprox(Eigen::Vector3d(2.5, -0.5, 0)));
  EXPECT_EQ(paired->times[0], 0.25);
  EXPECT_EQ(paired->unpaired, 0U);
}

TEST(Summarize, MedianAndNinetiethPercentileInterpolateOrderStatistics) {
  const ErrorStats s = Summarize({10, 9, 8, 7, 6, 5, 4, 3, 2, 1});
  EXPECT_DOUBLE_EQ(s.median, 5.5);
  EXPECT_DOUBLE_EQ(s.p90, 9.1);  // Rank 0.9 · 9 = 8.1.
  EXPECT_EQ(Summarize({}).p90, 0.0);
  EXPECT_EQ(Summarize({3.0}).p90, 3.0);
  EXPECT_NE(s.ToJson().find("\"p90\""), std::string::npos);
}

TEST(RobustAte, APlantedBlunderIsRejectedAndTheRmseIsBackToTheNoise) {
  const double sigma = 0.3;  // Per axis: a 2D error of RMS σ√2.
  std::vector<TimedPosition> reference = Fixes(500, sigma, 7);
  const auto estimate = Estimate(500);
  reference[250].position += Eigen::Vector3d(137.0, 0.0, 0.0);  // One 137 m blunder.
  auto ate = AbsoluteTrajectoryError(estimate, reference, Robust());
  ASSERT_TRUE(ate.ok()) << ate.status().ToString();
  EXPECT_EQ(ate->count, 500U);
  EXPECT_GT(ate->rmse, 5.0);  // 137 m / √500 ≈ 6.1 m: the plain figure is the blunder's.
  ASSERT_TRUE(ate->robust.has_value());
  const RobustAte& r = *ate->robust;
  EXPECT_EQ(r.rejected, 1U);
  EXPECT_EQ(r.kept.count, 499U);
  EXPECT_TRUE(r.converged);
  EXPECT_GE(r.rounds, 1);
  EXPECT_NEAR(r.kept.rmse, sigma * std::sqrt(2.0), 0.1 * sigma * std::sqrt(2.0));
  EXPECT_LT(r.kept.p90, 3 * sigma);
  EXPECT_LT(r.threshold, 5.0);
  // The refit undoes the reference's frame again (0.4 rad, (12, −7)).
  EXPECT_NEAR(Eigen::AngleAxisd(r.alignment.rotation).angle(), 0.4, 5e-3);
  EXPECT_NEAR(r.alignment.translation.x(), 12.0, 0.1);
  const nlohmann::json j = nlohmann::json::parse(ate->ToJson());
  EXPECT_EQ(j["robust"]["rejected"].get<int>(), 1);
  EXPECT_DOUBLE_EQ(j["robust"]["rmse"].get<double>(), r.kept.rmse);
  EXPECT_NE(j["robust"]["rule"].get<std::string>().find("1.4826 * MAD"), std::string::npos);
}

TEST(RobustAte, WithoutBlundersNothingIsRejected) {
  const auto ate = AbsoluteTrajectoryError(Estimate(500), Fixes(500, 0.3, 7), Robust());
  ASSERT_TRUE(ate.ok());
  ASSERT_TRUE(ate->robust.has_value());
  EXPECT_EQ(ate->robust->rejected, 0U);
  EXPECT_EQ(ate->robust->rounds, 0);
  EXPECT_TRUE(ate->robust->converged);
  EXPECT_EQ(ate->robust->kept.rmse, ate->rmse);
  EXPECT_EQ(ate->robust->kept.p90, ate->p90);
  // A perfect fit, whose residuals are rounding noise, rejects nothing either.
  const auto perfect = AbsoluteTrajectoryError(Estimate(50), Estimate(50), Robust());
  ASSERT_TRUE(perfect.ok());
  EXPECT_EQ(perfect->robust->rejected, 0U);
  // Off unless asked for.
  const auto plain = AbsoluteTrajectoryError(Estimate(50), Estimate(50), AteOptions());
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain->robust.has_value());
  EXPECT_TRUE(nlohmann::json::parse(plain->ToJson())["robust"].is_null());
}

TEST(RobustAte, HostileInputIsAnErrorOrFiniteNeverNaN) {
  const std::vector<Eigen::Vector3d> none;
  EXPECT_FALSE(RejectBlunders(none, none, AlignMode::kNone, RejectionOptions()).ok());
  EXPECT_FALSE(RejectBlunders(none, none, AlignMode::kSe2, RejectionOptions()).ok());
  const std::vector<Eigen::Vector3d> one = {Eigen::Vector3d(1, 2, 0)};
  EXPECT_FALSE(RejectBlunders(one, one, AlignMode::kSe2, RejectionOptions()).ok());
  auto single = RejectBlunders(one, one, AlignMode::kNone, RejectionOptions());
  ASSERT_TRUE(single.ok());
  EXPECT_EQ(single->rejected, 0U);
  // Every sample equal (a robot standing still under a fixed reference).
  const std::vector<Eigen::Vector3d> still(20, Eigen::Vector3d(3, 4, 0));
  for (AlignMode mode : {AlignMode::kNone, AlignMode::kSe2, AlignMode::kSe3}) {
    auto r = RejectBlunders(still, still, mode, RejectionOptions());
    ASSERT_TRUE(r.ok()) << ToString(mode) << ": " << r.status().ToString();
    EXPECT_EQ(r->rejected, 0U);
    EXPECT_TRUE(std::isfinite(r->kept.rmse) && std::isfinite(r->threshold));
  }
  // Three points in sim3, one far off: rejecting it would leave too few to fit.
  const std::vector<Eigen::Vector3d> tri = {
      Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, 1)};
  std::vector<Eigen::Vector3d> tri_off = tri;
  tri_off[2] += Eigen::Vector3d(50, 0, 0);
  auto small = RejectBlunders(tri, tri_off, AlignMode::kSim3, RejectionOptions());
  ASSERT_TRUE(small.ok()) << small.status().ToString();
  EXPECT_EQ(small->rejected, 0U);
  EXPECT_TRUE(std::isfinite(small->kept.rmse));
  std::vector<Eigen::Vector3d> nan = still;
  nan[3].x() = std::numeric_limits<double>::quiet_NaN();
  for (AlignMode mode : {AlignMode::kNone, AlignMode::kSe2}) {
    EXPECT_FALSE(RejectBlunders(nan, still, mode, RejectionOptions()).ok()) << ToString(mode);
  }
  EXPECT_FALSE(RejectBlunders(still, one, AlignMode::kNone, RejectionOptions()).ok());
  for (const RejectionOptions& bad : {RejectionOptions{0.0, 10, 1e-6},
                                      RejectionOptions{std::nan(""), 10, 1e-6},
                                      RejectionOptions{5.0, 0, 1e-6},
                                      RejectionOptions{5.0, 10, 0.0}}) {
    EXPECT_FALSE(RejectBlunders(still, still, AlignMode::kSe2, bad).ok());
  }
  // An ATE with nothing to pair is an error, not a figure.
  EXPECT_FALSE(AbsoluteTrajectoryError({}, Fixes(5, 0.1, 1), Robust()).ok());
  EXPECT_FALSE(AbsoluteTrajectoryError(Estimate(5), {}, Robust()).ok());
}

// A log whose only reference is GPS-like POSITION records, asynchronous
// with the estimate (0.1 s after each of its samples), one of them a
// blunder, one in a gap of the estimate.
SensorLog GpsLog() {
  SensorLog log;
  const auto fixes = Fixes(400, 0.3, 3);
  for (std::size_t i = 0; i < fixes.size(); ++i) {
    PositionRecord p;
    p.time_s = fixes[i].time_s + 0.1;
    p.position = fixes[i].position.head<2>();
    if (i == 123) p.position.x() += 137.0;
    log.records.emplace_back(p);
  }
  return log;
}

TEST(AteAgainstLog, EvalAndRunPairAndRejectAlike) {
  const SensorLog log = GpsLog();
  std::vector<TimedPosition> estimate = Estimate(400);
  estimate.erase(estimate.begin() + 200, estimate.begin() + 210);  // A 2.2 s gap.
  std::string reference;
  const auto run = AteAgainstLog(estimate, log, &reference);
  ASSERT_TRUE(run.has_value());
  EXPECT_EQ(reference, "position");
  // `fullslam eval` of the same trajectory against truth.tum (identity
  // rotations for POSITION records), with its default options.
  std::vector<TimedPose> est_poses, ref_poses;
  for (const auto& x : estimate)
    est_poses.push_back(TimedPose2d(x.time_s, x.position.x(), x.position.y(), 0.0));
  for (const auto& r : log.records) {
    const auto& p = std::get<PositionRecord>(r);
    ref_poses.push_back(TimedPose2d(p.time_s, p.position.x(), p.position.y(), 0.0));
  }
  auto eval = EvaluateTrajectory(est_poses, ref_poses, TrajectoryEvalOptions());
  ASSERT_TRUE(eval.ok()) << eval.status().ToString();
  EXPECT_TRUE(eval->position_reference);
  EXPECT_EQ(eval->align, AlignMode::kSe2);
  // Interpolated between samples 0.2 s apart; the last fix (after the
  // estimate's end) and those in the 2.2 s gap are left unpaired.
  EXPECT_EQ(run->unpaired, 12U);
  EXPECT_EQ(run->count, 388U);
  EXPECT_EQ(eval->ate.count, run->count);
  EXPECT_EQ(eval->ate.unpaired, run->unpaired);
  EXPECT_EQ(eval->ate.rmse, run->rmse);
  EXPECT_EQ(eval->ate.p90, run->p90);
  ASSERT_TRUE(run->robust && eval->ate.robust);
  EXPECT_EQ(run->robust->rejected, 1U);
  EXPECT_EQ(eval->ate.robust->rejected, run->robust->rejected);
  EXPECT_EQ(eval->ate.robust->kept.rmse, run->robust->kept.rmse);
  EXPECT_EQ(eval->ate.robust->kept.median, run->robust->kept.median);
  EXPECT_EQ(eval->ate.robust->kept.p90, run->robust->kept.p90);
  EXPECT_EQ(eval->ate.ToJson(), run->ToJson());
  // Against TRUTH poses there is no rejection, in either.
  SensorLog truth_log;
  for (const auto& x : Estimate(50)) {
    TruthRecord t;
    t.time_s = x.time_s;
    t.pose = Pose2(x.position.x(), x.position.y(), 0.3);
    truth_log.records.emplace_back(t);
  }
  const auto truth_ate = AteAgainstLog(Estimate(50), truth_log, &reference);
  ASSERT_TRUE(truth_ate.has_value());
  EXPECT_EQ(reference, "truth");
  EXPECT_FALSE(truth_ate->robust.has_value());
  // Explicitly off in eval.
  TrajectoryEvalOptions off;
  off.reject_mad_k = 0.0;
  auto plain = EvaluateTrajectory(est_poses, ref_poses, off);
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain->ate.robust.has_value());
  EXPECT_EQ(plain->ate.rmse, run->rmse);
}

}  // namespace
}  // namespace fullslam
