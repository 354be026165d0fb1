#include "fullslam/geometry/range_bearing.h"

#include <gtest/gtest.h>

#include "testing/numeric_jacobian.h"

namespace fullslam {
namespace {

using testing::JacobianTolerance;
using testing::MatricesNear;
using testing::NumericJacobian;

TEST(RangeBearing, InverseModelInvertsTheModel) {
  const Pose2 x(1, -2, 2.5);
  const Eigen::Vector2d z(4.5, -0.7);
  const Eigen::Vector2d l = InverseRangeBearing(x, z);
  EXPECT_TRUE(MatricesNear(ObserveRangeBearing(x, l), z, 1e-12));
}

// z(a) − z(b) with the bearing wrapped.
Eigen::VectorXd Difference(const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  return Eigen::Vector2d(a.x() - b.x(), WrapAngle(a.y() - b.y()));
}

TEST(RangeBearing, JacobiansMatchNumeric) {
  testing::TestRng rng(21);
  for (int k = 0; k < 10; ++k) {
    const Pose2 x(rng.Uniform(-5, 5), rng.Uniform(-5, 5), rng.Uniform(-3, 3));
    const Eigen::Vector2d l(rng.Uniform(-10, 10), rng.Uniform(-10, 10));
    const Eigen::Vector2d z(rng.Uniform(0.5, 10), rng.Uniform(-3, 3));
    Eigen::Matrix<double, 2, 3> J_x;
    Eigen::Matrix2d J_l;
    ObserveRangeBearing(x, l, &J_x, &J_l);
    EXPECT_TRUE(MatricesNear(J_x,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Difference(ObserveRangeBearing(x.Plus(d), l),
                                                     ObserveRangeBearing(x, l));
                                 },
                                 3),
                             JacobianTolerance()));
    EXPECT_TRUE(MatricesNear(J_l,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Difference(ObserveRangeBearing(x, l + d),
                                                     ObserveRangeBearing(x, l));
                                 },
                                 2),
                             JacobianTolerance()));
    Eigen::Matrix<double, 2, 3> G_x;
    Eigen::Matrix2d G_z;
    InverseRangeBearing(x, z, &G_x, &G_z);
    EXPECT_TRUE(MatricesNear(G_x,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(InverseRangeBearing(x.Plus(d), z));
                                 },
                                 3),
                             JacobianTolerance()));
    EXPECT_TRUE(MatricesNear(G_z,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(InverseRangeBearing(x, z + d));
                                 },
                                 2),
                             JacobianTolerance()));
  }
}

TEST(UnicycleIncrement, JacobianMatchesNumericIncludingStraightMotion) {
  for (const auto& motion : {std::pair{1.0, 0.0}, {1.0, 1e-7}, {0.5, 0.8}, {2.0, -1.5}}) {
    // Plain locals: a lambda may not capture structured bindings before C++20.
    const double v = motion.first, omega = motion.second;
    const double dt = 0.3;
    Eigen::Matrix<double, 3, 2> J;
    UnicycleIncrement(v, omega, dt, &J);
    EXPECT_TRUE(MatricesNear(J,
                             NumericJacobian(
                                 [&](const Eigen::VectorXd& d) {
                                   return Eigen::VectorXd(
                                       UnicycleIncrement(v + d[0], omega + d[1], dt).ToVector());
                                 },
                                 2),
                             JacobianTolerance()))
        << v << " " << omega;
  }
  const Pose2 straight = UnicycleIncrement(2.0, 0.0, 0.5);
  EXPECT_DOUBLE_EQ(straight.x(), 1.0);
  EXPECT_DOUBLE_EQ(straight.y(), 0.0);
  // A quarter circle of radius 1.
  const Pose2 arc = UnicycleIncrement(kPi / 2, kPi / 2, 1.0);
  EXPECT_NEAR(arc.x(), 1.0, 1e-12);
  EXPECT_NEAR(arc.y(), 1.0, 1e-12);
}

}  // namespace
}  // namespace fullslam
