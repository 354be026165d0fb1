#include "fullslam/graph/factor_errors.h"

#include <gtest/gtest.h>

#include "testing/numeric_jacobian.h"

namespace fullslam {
namespace {

using testing::JacobianTolerance;
using testing::MatricesNear;
using testing::NumericJacobian;

std::vector<Pose2> Poses2() {
  std::vector<Pose2> poses = {
      Pose2(), Pose2(1e-8, 1e-8, -1e-8), Pose2(2, -1, kPi - 1e-7), Pose2(-1, 3, -kPi + 1e-7)};
  testing::TestRng rng(3);
  for (int i = 0; i < 6; ++i) {
    poses.emplace_back(rng.Uniform(-5, 5), rng.Uniform(-5, 5), rng.Uniform(-kPi, kPi));
  }
  return poses;
}

std::vector<Pose3> Poses3() {
  std::vector<Pose3> poses = {
      Pose3(), Pose3(QuaternionExp(Eigen::Vector3d(1e-8, -1e-8, 0)), Eigen::Vector3d(0, 1e-8, 0))};
  testing::TestRng rng(5);
  for (int i = 0; i < 6; ++i) {
    poses.emplace_back(
        QuaternionExp(Eigen::Vector3d(rng.Uniform(-2, 2), rng.Uniform(-2, 2), rng.Uniform(-2, 2))),
        Eigen::Vector3d(rng.Uniform(-5, 5), rng.Uniform(-5, 5), rng.Uniform(-5, 5)));
  }
  return poses;
}

TEST(BetweenPose2Error, IsZeroForConsistentMeasurement) {
  const Pose2 a(1, 2, 0.3), b(-2, 0.5, 2.9);
  EXPECT_NEAR(BetweenPose2Error(a, b, a.Between(b)).norm(), 0, 1e-12);
}

TEST(BetweenPose2Error, MatchesG2oDefinition) {
  // g2o: e = toVector(z⁻¹ (xᵢ⁻¹ xⱼ)).
  const Pose2 a(1, 2, 0.3), b(-2, 0.5, 2.9), z(0.5, -0.1, 3.0);
  const Pose2 expected = z.Inverse() * (a.Inverse() * b);
  EXPECT_TRUE(MatricesNear(BetweenPose2Error(a, b, z), expected.ToVector(), 1e-12));
}

TEST(BetweenPose2Error, JacobiansMatchNumeric) {
  const auto poses = Poses2();
  for (std::size_t k = 0; k + 1 < poses.size(); ++k) {
    const Pose2 a = poses[k], b = poses[k + 1];
    const Pose2 z = a.Between(b).Plus(Eigen::Vector3d(0.1, -0.05, 0.02));
    Eigen::Matrix3d J_a, J_b;
    BetweenPose2Error(a, b, z, &J_a, &J_b);
    EXPECT_TRUE(MatricesNear(J_a,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(BetweenPose2Error(a.Plus(d), b, z));
                                 },
                                 3),
                             JacobianTolerance()));
    EXPECT_TRUE(MatricesNear(J_b,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(BetweenPose2Error(a, b.Plus(d), z));
                                 },
                                 3),
                             JacobianTolerance()));
  }
}

TEST(BetweenPose3Error, MatchesG2oDefinition) {
  const auto p = Poses3();
  const Pose3 z = p[4];
  const Pose3 E = z.Inverse() * (p[2].Inverse() * p[3]);
  Eigen::Quaterniond q = E.rotation();
  if (q.w() < 0) q.coeffs() = -q.coeffs();
  const Vector6d e = BetweenPose3Error(p[2], p[3], z);
  EXPECT_TRUE(MatricesNear(e.head<3>(), E.translation(), 1e-12));
  EXPECT_TRUE(MatricesNear(e.tail<3>(), q.vec(), 1e-12));
}

TEST(BetweenPose3Error, JacobiansMatchNumeric) {
  const auto poses = Poses3();
  Vector6d noise;
  noise << 0.1, -0.1, 0.05, 0.02, -0.03, 0.01;
  for (std::size_t k = 0; k + 1 < poses.size(); ++k) {
    const Pose3 a = poses[k], b = poses[k + 1];
    for (const Pose3& z : {a.Between(b), a.Between(b).Plus(noise), poses[(k + 3) % poses.size()]}) {
      Matrix6d J_a, J_b;
      BetweenPose3Error(a, b, z, &J_a, &J_b);
      EXPECT_TRUE(MatricesNear(J_a,
                               NumericJacobian(
                                   [&](const Eigen::VectorXd& d) {
                                     return Eigen::VectorXd(BetweenPose3Error(a.Plus(d), b, z));
                                   },
                                   6),
                               JacobianTolerance()));
      EXPECT_TRUE(MatricesNear(J_b,
                               NumericJacobian(
                                   [&](const Eigen::VectorXd& d) {
                                     return Eigen::VectorXd(BetweenPose3Error(a, b.Plus(d), z));
                                   },
                                   6),
                               JacobianTolerance()));
    }
  }
}

TEST(PosePoint2Error, JacobiansMatchNumeric) {
  const Eigen::Vector2d l(3, -1), z(0.5, 0.2);
  for (const Pose2& x : Poses2()) {
    Eigen::Matrix<double, 2, 3> J_x;
    Eigen::Matrix2d J_l;
    PosePoint2Error(x, l, z, &J_x, &J_l);
    EXPECT_TRUE(MatricesNear(J_x,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(PosePoint2Error(x.Plus(d), l, z));
                                 },
                                 3),
                             JacobianTolerance()));
    EXPECT_TRUE(MatricesNear(
        J_l,
        NumericJacobian(
            [&](const Eigen::VectorXd& d) { return Eigen::VectorXd(PosePoint2Error(x, l + d, z)); },
            2),
        JacobianTolerance()));
  }
}

TEST(RangeBearingError, IsZeroAtTheMeasuredPoint) {
  const Pose2 x(1, 1, kPi / 2);
  // A point 2 m ahead and 1 m to the left of the robot.
  const Eigen::Vector2d l(0, 3);
  const Eigen::Vector2d z(std::sqrt(5.0), std::atan2(1.0, 2.0));
  EXPECT_NEAR(RangeBearingError(x, l, z).norm(), 0, 1e-12);
}

TEST(RangeBearingError, WrapsTheBearingNearPi) {
  const Pose2 x(0, 0, 0);
  const Eigen::Vector2d l(-1, -1e-9);  // Bearing ≈ −π.
  const Eigen::Vector2d z(1, kPi - 1e-9);
  EXPECT_LT(std::abs(RangeBearingError(x, l, z)[1]), 1e-8);
}

TEST(RangeBearingError, JacobiansMatchNumeric) {
  const Eigen::Vector2d z(4, 0.3);
  for (const Pose2& x : Poses2()) {
    const Eigen::Vector2d l = x.translation() + Eigen::Vector2d(2.5, -1.5);
    Eigen::Matrix<double, 2, 3> J_x;
    Eigen::Matrix2d J_l;
    RangeBearingError(x, l, z, &J_x, &J_l);
    EXPECT_TRUE(MatricesNear(J_x,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(RangeBearingError(x.Plus(d), l, z));
                                 },
                                 3),
                             JacobianTolerance()));
    EXPECT_TRUE(MatricesNear(J_l,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(RangeBearingError(x, l + d, z));
                                 },
                                 2),
                             JacobianTolerance()));
  }
}

TEST(PosePoint3Error, JacobiansMatchNumeric) {
  const auto poses = Poses3();
  const Pose3 offset(QuaternionExp(Eigen::Vector3d(0.1, 0.2, -0.3)), Eigen::Vector3d(0.2, 0, 0.5));
  const Eigen::Vector3d l(2, -1, 4), z(0.1, 0.2, 0.3);
  for (const Pose3& x : poses) {
    for (const Pose3& o : {Pose3(), offset}) {
      Eigen::Matrix<double, 3, 6> J_x;
      Eigen::Matrix3d J_l;
      PosePoint3Error(x, l, o, z, &J_x, &J_l);
      EXPECT_TRUE(MatricesNear(J_x,
                               NumericJacobian(
                                   [&](const Eigen::VectorXd& d) {
                                     return Eigen::VectorXd(PosePoint3Error(x.Plus(d), l, o, z));
                                   },
                                   6),
                               JacobianTolerance()));
      EXPECT_TRUE(MatricesNear(J_l,
                               NumericJacobian(
                                   [&](const Eigen::VectorXd& d) {
                                     return Eigen::VectorXd(PosePoint3Error(x, l + d, o, z));
                                   },
                                   3),
                               JacobianTolerance()));
    }
  }
}

TEST(FactorChi2, IsEtOmegaE) {
  Graph graph;
  ASSERT_TRUE(graph.AddVariable(Variable::FromPose2(0, Pose2())).ok());
  ASSERT_TRUE(graph.AddVariable(Variable::FromPose2(1, Pose2(1, 0, 0))).ok());
  Eigen::Matrix3d info;
  info << 2, 0.5, 0, 0.5, 3, 0, 0, 0, 10;
  const Factor f = Factor::BetweenPose2(0, 1, Pose2(0.9, 0.1, 0.05), info);
  const Eigen::Vector3d e = BetweenPose2Error(Pose2(), Pose2(1, 0, 0), Pose2(0.9, 0.1, 0.05));
  EXPECT_NEAR(FactorChi2(f, graph), e.dot(info * e), 1e-14);
}

}  // namespace
}  // namespace fullslam
