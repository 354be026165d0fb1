#include "fullslam/eval/metrics.h"

#include <cmath>

#include <limits>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "testing/numeric_jacobian.h"

namespace fullslam {
namespace {

// The ATE options of `mode`, pairing only samples within `max_dt` (no
// interpolation).
AteOptions Exact(AlignMode mode, double max_dt) {
  AteOptions o;
  o.align = mode;
  o.pairing = {max_dt, 0.0};
  return o;
}

std::vector<Eigen::Vector3d> Points(int n, bool planar) {
  testing::TestRng rng(5);
  std::vector<Eigen::Vector3d> p;
  for (int i = 0; i < n; ++i) {
    p.emplace_back(rng.Uniform(-10, 10), rng.Uniform(-10, 10), planar ? 0.0 : rng.Uniform(-3, 3));
  }
  return p;
}

TEST(Align, RecoversAKnownRigidTransform) {
  const auto est = Points(50, false);
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::Vector3d t(1, -2, 0.5);
  std::vector<Eigen::Vector3d> gt;
  for (const auto& p : est) gt.push_back(R * p + t);
  auto a = Align(est, gt, AlignMode::kSe3);
  ASSERT_TRUE(a.ok());
  EXPECT_TRUE(testing::MatricesNear(a->rotation, R, 1e-9));
  EXPECT_TRUE(testing::MatricesNear(a->translation, t, 1e-9));
  EXPECT_NEAR(a->scale, 1.0, 1e-9);
}

TEST(Align, RecoversScaleForSim3AndPlanarMotionForSe2) {
  const auto est = Points(40, false);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(-1.2, Eigen::Vector3d::UnitY()).toRotationMatrix();
  std::vector<Eigen::Vector3d> gt;
  for (const auto& p : est) gt.push_back(2.5 * (R * p) + Eigen::Vector3d(3, 0, 1));
  auto a = Align(est, gt, AlignMode::kSim3);
  ASSERT_TRUE(a.ok());
  EXPECT_NEAR(a->scale, 2.5, 1e-9);
  EXPECT_TRUE(testing::MatricesNear(a->rotation, R, 1e-9));
  const auto planar = Points(30, true);
  const Eigen::Matrix3d Rz = Eigen::AngleAxisd(2.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  std::vector<Eigen::Vector3d> gt2;
  for (const auto& p : planar) gt2.push_back(Rz * p + Eigen::Vector3d(-4, 7, 0));
  auto b = Align(planar, gt2, AlignMode::kSe2);
  ASSERT_TRUE(b.ok());
  EXPECT_TRUE(testing::MatricesNear(b->rotation, Rz, 1e-9));
  EXPECT_TRUE(testing::MatricesNear(b->translation, Eigen::Vector3d(-4, 7, 0), 1e-9));
}

TEST(Ate, OfATrajectoryAgainstItselfIsZero) {
  std::vector<TimedPosition> traj;
  const auto p = Points(20, true);
  for (std::size_t i = 0; i < p.size(); ++i) traj.push_back({static_cast<double>(i), p[i]});
  auto ate = AbsoluteTrajectoryError(traj, traj, Exact(AlignMode::kSe2, 1e-9));
  ASSERT_TRUE(ate.ok());
  EXPECT_NEAR(ate->rmse, 0.0, 1e-12);
  EXPECT_EQ(ate->count, 20u);
}

TEST(Ate, WithoutAlignmentIsTheRmsOfAConstantOffset) {
  std::vector<TimedPosition> a, b;
  for (int i = 0; i < 10; ++i) {
    a.push_back({1.0 * i, Eigen::Vector3d(i, 0, 0)});
    b.push_back({1.0 * i, Eigen::Vector3d(i, 0.5, 0)});
  }
  auto ate = AbsoluteTrajectoryError(a, b, Exact(AlignMode::kNone, 1e-9));
  ASSERT_TRUE(ate.ok());
  EXPECT_NEAR(ate->rmse, 0.5, 1e-12);
  EXPECT_NEAR(ate->median, 0.5, 1e-12);
}

TEST(ChiSquareBounds, MatchTabulatedValues) {
  // χ²_60(0.025) = 40.48, χ²_60(0.975) = 83.30; divided by 30 runs.
  const auto [lo, hi] = ChiSquareBounds(2, 30, 0.95);
  EXPECT_NEAR(lo * 30, 40.4817, 1e-3);
  EXPECT_NEAR(hi * 30, 83.2977, 1e-3);
}

}  // namespace
}  // namespace fullslam

namespace fullslam {
namespace {

TimedPose Planar(double t, double x, double y, double yaw) {
  TimedPose p;
  p.time_s = t;
  p.translation = Eigen::Vector3d(x, y, 0);
  p.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()));
  return p;
}

TEST(Rpe, OnAConstructedDriftHasTheKnownValue) {
  // Truth: straight, 1 m per frame. Estimate: 1.1 m per frame and a yaw
  // drift of 0.01 rad per frame. Over 1 frame the relative motion error is
  // R(−0)·((1.1 cos … ) …): the rotation error is 0.01 rad exactly, and the
  // translation error is the chord |(1.1, 0) − (1, 0)| rotated, i.e. 0.1 m.
  std::vector<TimedPose> truth, estimate;
  double x = 0, y = 0, yaw = 0;
  for (int i = 0; i < 50; ++i) {
    truth.push_back(Planar(i, i, 0, 0));
    estimate.push_back(Planar(i, x, y, yaw));
    x += 1.1 * std::cos(yaw);
    y += 1.1 * std::sin(yaw);
    yaw += 0.01;
  }
  auto rpe = RelativePoseError(estimate, truth, 1, PairingOptions{1e-9, 0.0});
  ASSERT_TRUE(rpe.ok()) << rpe.status().ToString();
  EXPECT_NEAR(rpe->rotation.mean, 0.01, 1e-12);
  EXPECT_NEAR(rpe->rotation.max, 0.01, 1e-12);
  EXPECT_NEAR(rpe->translation.mean, 0.1, 1e-12);
  EXPECT_EQ(rpe->translation.count, 49u);
  // Against itself: zero.
  auto self = RelativePoseError(truth, truth, 5, PairingOptions{1e-9, 0.0});
  ASSERT_TRUE(self.ok());
  EXPECT_NEAR(self->translation.max, 0.0, 1e-12);
}

}  // namespace
}  // namespace fullslam

namespace fullslam {
namespace {

TEST(MonteCarlo, SummaryAveragesRunsAndCountsStepsInsideTheBounds) {
  // 50 runs of 3-dof values all equal to 3 (the expectation): every step is inside.
  std::vector<std::vector<double>> series(50, std::vector<double>(20, 3.0));
  series[0][5] = 3.0 + 50 * 10.0;  // One wild run at step 5: average 13, outside.
  const MonteCarloSummary s = SummarizeMonteCarlo(series, 3);
  ASSERT_EQ(s.average.size(), 20u);
  EXPECT_NEAR(s.average[0], 3.0, 1e-12);
  EXPECT_NEAR(s.average[5], 13.0, 1e-12);
  EXPECT_NEAR(s.fraction_inside, 19.0 / 20.0, 1e-12);
  EXPECT_LT(s.lower, 3.0);
  EXPECT_GT(s.upper, 3.0);
}

TEST(LandmarkError, MatchesEachEstimateToOneTrueLandmark) {
  const std::vector<Eigen::Vector2d> truth = {{0, 0}, {10, 0}, {0, 10}};
  const std::vector<Eigen::Vector2d> estimate = {{0.1, 0}, {10, 0.2}, {50, 50}};
  const LandmarkErrorStats s = LandmarkError(estimate, truth, Alignment(), 1.0);
  EXPECT_EQ(s.error.count, 2u);
  EXPECT_EQ(s.unmatched, 1u);
  EXPECT_NEAR(s.error.max, 0.2, 1e-12);
}

}  // namespace
}  // namespace fullslam

namespace fullslam {
namespace {

// A stationary trajectory used to give a sim3 scale of -nan with success.
TEST(Align, DegenerateInputsAreErrorsNeverNonFiniteFigures) {
  const std::vector<Eigen::Vector3d> still(4, Eigen::Vector3d(1, 2, 0));
  const std::vector<Eigen::Vector3d> moving = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0.5}};
  auto a = Align(still, moving, AlignMode::kSim3);
  ASSERT_FALSE(a.ok());
  EXPECT_NE(a.status().message().find("estimated positions do not spread (variance 0); use "
                                      "--align se3"),
            std::string::npos)
      << a.status().message();
  auto b = Align(moving, still, AlignMode::kSim3);
  ASSERT_FALSE(b.ok());
  EXPECT_NE(b.status().message().find("ground-truth positions do not spread"), std::string::npos);
  // Rigid alignments of a stationary trajectory are defined (any rotation fits).
  for (AlignMode mode : {AlignMode::kSe2, AlignMode::kSe3}) {
    auto c = Align(still, moving, mode);
    ASSERT_TRUE(c.ok()) << c.status().ToString();
    EXPECT_TRUE(c->rotation.allFinite() && c->translation.allFinite());
  }
  std::vector<Eigen::Vector3d> nan = moving;
  nan[2].x() = std::nan("");
  for (AlignMode mode : {AlignMode::kSe2, AlignMode::kSe3, AlignMode::kSim3}) {
    EXPECT_FALSE(Align(nan, moving, mode).ok()) << ToString(mode);
  }
  std::vector<TimedPosition> est, gt;
  for (std::size_t i = 0; i < moving.size(); ++i) {
    est.push_back({static_cast<double>(i), still[i]});
    gt.push_back({static_cast<double>(i), moving[i]});
  }
  EXPECT_FALSE(AbsoluteTrajectoryError(est, gt, Exact(AlignMode::kSim3, 0.01)).ok());
  est[1].position.y() = std::nan("");
  EXPECT_FALSE(AbsoluteTrajectoryError(est, gt, Exact(AlignMode::kNone, 0.01)).ok());
}

TEST(RelativePoseError, ADeltaLongerThanThePathAndNonFinitePosesAreErrors) {
  std::vector<TimedPose> poses;
  for (int i = 0; i < 3; ++i) poses.push_back(TimedPose2d(i, i, 0, 0));
  auto long_delta = RelativePoseError(poses, poses, 3, PairingOptions{0.01, 0.0});
  ASSERT_FALSE(long_delta.ok());
  EXPECT_NE(long_delta.status().message().find("RPE needs more than 3"), std::string::npos);
  std::vector<TimedPose> broken = poses;
  broken[1].translation.x() = std::nan("");
  EXPECT_FALSE(RelativePoseError(broken, poses, 1, PairingOptions{0.01, 0.0}).ok());
}

}  // namespace
}  // namespace fullslam

namespace fullslam {
namespace {

// A covariance that is not positive definite claims no uncertainty along
// some direction: the NEES is +∞ there, not a value of either sign.
TEST(Nees, IsTheMahalanobisSquareAndInfiniteForASingularCovariance) {
  Eigen::Matrix2d p;
  p << 4.0, 0.0, 0.0, 1.0;
  EXPECT_DOUBLE_EQ(Nees(Eigen::Vector2d(2.0, 1.0), p), 2.0);
  Eigen::Matrix3d collapsed = Eigen::Matrix3d::Zero();
  collapsed(0, 0) = 1e-4;
  collapsed(1, 1) = 1e-4;  // Heading: no spread at all.
  EXPECT_EQ(Nees(Eigen::Vector3d(0.01, 0.01, 0.001), collapsed),
            std::numeric_limits<double>::infinity());
  Eigen::Matrix2d indefinite;
  indefinite << 1.0, 2.0, 2.0, 1.0;
  EXPECT_EQ(Nees(Eigen::Vector2d(1.0, 0.0), indefinite), std::numeric_limits<double>::infinity());
}

}  // namespace
}  // namespace fullslam
