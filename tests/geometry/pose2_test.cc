#include "fullslam/geometry/pose2.h"

#include <gtest/gtest.h>

#include "testing/numeric_jacobian.h"

namespace fullslam {
namespace {

using testing::JacobianTolerance;
using testing::MatricesNear;
using testing::NumericJacobian;

std::vector<Pose2> SamplePoses() {
  std::vector<Pose2> poses = {
      Pose2(), Pose2(1e-8, -1e-8, 1e-8), Pose2(1, 2, kPi - 1e-9), Pose2(-3, 0.5, -kPi + 1e-9)};
  testing::TestRng rng(7);
  for (int i = 0; i < 8; ++i) {
    poses.emplace_back(rng.Uniform(-10, 10), rng.Uniform(-10, 10), rng.Uniform(-kPi, kPi));
  }
  return poses;
}

TEST(WrapAngle, MapsIntoHalfOpenInterval) {
  EXPECT_DOUBLE_EQ(WrapAngle(kPi), kPi);
  EXPECT_DOUBLE_EQ(WrapAngle(-kPi), kPi);
  EXPECT_NEAR(WrapAngle(3 * kPi + 0.5), -kPi + 0.5, 1e-12);
  EXPECT_NEAR(WrapAngle(-7.0), -7.0 + 2 * kPi, 1e-12);
  EXPECT_DOUBLE_EQ(WrapAngle(0.25), 0.25);
}

TEST(Pose2, ComposeWithInverseIsIdentity) {
  for (const Pose2& a : SamplePoses()) {
    const Pose2 e = a * a.Inverse();
    EXPECT_NEAR(e.x(), 0, 1e-12);
    EXPECT_NEAR(e.y(), 0, 1e-12);
    EXPECT_NEAR(e.theta(), 0, 1e-12);
  }
}

TEST(Pose2, BetweenIsInverseCompose) {
  const auto poses = SamplePoses();
  for (std::size_t i = 0; i + 1 < poses.size(); ++i) {
    const Pose2 d = poses[i].Between(poses[i + 1]);
    const Pose2 back = poses[i] * d;
    EXPECT_NEAR(back.Minus(poses[i + 1]).norm(), 0, 1e-12);
  }
}

TEST(Pose2, ComposeIsAssociative) {
  const auto p = SamplePoses();
  const Pose2 a = (p[4] * p[5]) * p[6];
  const Pose2 b = p[4] * (p[5] * p[6]);
  EXPECT_NEAR(a.Minus(b).norm(), 0, 1e-12);
}

TEST(Pose2, PlusMinusRoundTrip) {
  for (const Pose2& a : SamplePoses()) {
    const Eigen::Vector3d d(0.3, -0.2, 0.4);
    EXPECT_TRUE(MatricesNear(a.Plus(d).Minus(a), d, 1e-12));
  }
}

TEST(Pose2, JacobiansMatchNumeric) {
  const auto poses = SamplePoses();
  for (std::size_t k = 0; k + 1 < poses.size(); ++k) {
    const Pose2 a = poses[k], b = poses[k + 1];
    Pose2::Jacobian J_a, J_b, J_inv;
    a.Compose(b, &J_a, &J_b);
    EXPECT_TRUE(MatricesNear(J_a,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(a.Plus(d).Compose(b).Minus(a.Compose(b)));
                                 },
                                 3),
                             JacobianTolerance()));
    EXPECT_TRUE(MatricesNear(J_b,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(a.Compose(b.Plus(d)).Minus(a.Compose(b)));
                                 },
                                 3),
                             JacobianTolerance()));
    a.Between(b, &J_a, &J_b);
    EXPECT_TRUE(MatricesNear(J_a,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(a.Plus(d).Between(b).Minus(a.Between(b)));
                                 },
                                 3),
                             JacobianTolerance()));
    EXPECT_TRUE(MatricesNear(J_b,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(a.Between(b.Plus(d)).Minus(a.Between(b)));
                                 },
                                 3),
                             JacobianTolerance()));
    a.Inverse(&J_inv);
    EXPECT_TRUE(MatricesNear(J_inv,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(a.Plus(d).Inverse().Minus(a.Inverse()));
                                 },
                                 3),
                             JacobianTolerance()));
    const Eigen::Vector2d p(b.x(), b.y());
    Eigen::Matrix<double, 2, 3> J_q_pose;
    Eigen::Matrix2d J_q_p;
    a.TransformTo(p, &J_q_pose, &J_q_p);
    EXPECT_TRUE(MatricesNear(
        J_q_pose,
        NumericJacobian(
            [&](const Eigen::VectorXd& d) { return Eigen::VectorXd(a.Plus(d).TransformTo(p)); }, 3),
        JacobianTolerance()));
    EXPECT_TRUE(MatricesNear(
        J_q_p,
        NumericJacobian(
            [&](const Eigen::VectorXd& d) { return Eigen::VectorXd(a.TransformTo(p + d)); }, 2),
        JacobianTolerance()));
  }
}

TEST(Pose2, TransformFromInvertsTransformTo) {
  const Pose2 a(1, 2, 0.7);
  const Eigen::Vector2d p(-3, 4);
  EXPECT_TRUE(MatricesNear(a.TransformFrom(a.TransformTo(p)), p, 1e-12));
}

}  // namespace
}  // namespace fullslam
