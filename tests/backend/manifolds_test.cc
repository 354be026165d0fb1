#include "backend/manifolds.h"

#include <ceres/manifold_test_utils.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "fullslam/geometry/angle.h"
#include "fullslam/geometry/pose3.h"

namespace fullslam::internal {
namespace {

using ceres::HasCorrectMinusJacobianAt;
using ceres::HasCorrectPlusJacobianAt;
using ceres::HasCorrectRightMultiplyByPlusJacobianAt;
using ceres::Matrix;
using ceres::MinusPlusIsIdentityAt;
using ceres::MinusPlusJacobianIsIdentityAt;
using ceres::PlusMinusIsIdentityAt;
using ceres::Vector;
using ceres::XMinusXIsZeroAt;
using ceres::XPlusZeroIsXAt;

TEST(Pose2Manifold, InvariantsHold) {
  Pose2Manifold manifold;
  // Near ±π, but further than the Ridders steps of the check, which would
  // cross the wrap.
  for (double theta : {0.0, 1.0, kPi - 0.1, -kPi + 0.1}) {
    Vector x(3), delta(3), y(3);
    x << 1, -2, theta;
    delta << 0.1, 0.2, 0.3;
    y << 0.5, 0.5, -theta / 2;
    EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(manifold, x, delta, y, 1e-9);
  }
}

TEST(Pose3Manifold, InvariantsHold) {
  Pose3Manifold manifold;
  for (const Eigen::Vector3d& w :
       {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(0.3, -0.2, 0.1), Eigen::Vector3d(0, 2.5, 1.0)}) {
    const Eigen::Quaterniond q = QuaternionExp(w);
    const Eigen::Quaterniond qy = QuaternionExp(Eigen::Vector3d(-0.2, 0.1, 0.4));
    Vector x(7), delta(6), y(7);
    x << 1, 2, 3, q.x(), q.y(), q.z(), q.w();
    delta << 0.1, -0.1, 0.2, 0.05, -0.02, 0.1;
    y << -1, 0, 1, qy.x(), qy.y(), qy.z(), qy.w();
    EXPECT_THAT_MANIFOLD_INVARIANTS_HOLD(manifold, x, delta, y, 1e-9);
  }
}

TEST(Pose3Manifold, LiftJacobianIsLeftInverseOfPlusJacobian) {
  Pose3Manifold manifold;
  const Eigen::Quaterniond q = QuaternionExp(Eigen::Vector3d(0.4, -1.0, 0.2));
  const double x[7] = {0, 0, 0, q.x(), q.y(), q.z(), q.w()};
  Eigen::Matrix<double, 7, 6, Eigen::RowMajor> plus;
  manifold.PlusJacobian(x, plus.data());
  const Eigen::Matrix3d product = QuaternionLiftJacobian(x + 3) * plus.bottomRightCorner<4, 3>();
  EXPECT_TRUE(product.isApprox(Eigen::Matrix3d::Identity(), 1e-12));
}

}  // namespace
}  // namespace fullslam::internal
