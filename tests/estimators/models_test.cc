// The models' analytic Jacobians against central differences.
#include <gtest/gtest.h>

#include "fullslam/estimators/slam_model.h"
#include "testing/numeric_jacobian.h"

namespace fullslam {
namespace {

void ExpectJacobiansMatch(const SlamModel& model) {
  const Eigen::Vector3d x(1.0, -2.0, 0.7);
  const Pose2 u(0.4, 0.1, -0.2);
  const Eigen::Vector2d l(4.0, 1.5), z(3.0, 0.4);
  const double tol = testing::JacobianTolerance();
  Eigen::Matrix3d F, G;
  model.Move(x, u, &F, &G);
  EXPECT_TRUE(testing::MatricesNear(F,
                                    testing::NumericJacobian(
                                        [&](const Eigen::VectorXd& d) {
                                          return Eigen::VectorXd(model.StateDifference(
                                              model.Move(x + d, u), model.Move(x, u)));
                                        },
                                        3),
                                    tol))
      << model.name();
  EXPECT_TRUE(testing::MatricesNear(G,
                                    testing::NumericJacobian(
                                        [&](const Eigen::VectorXd& d) {
                                          return Eigen::VectorXd(model.StateDifference(
                                              model.Move(x, Pose2::FromVector(u.ToVector() + d)),
                                              model.Move(x, u)));
                                        },
                                        3),
                                    tol))
      << model.name();
  SlamModel::RobotJacobian H_R, G_R;
  Eigen::Matrix2d H_L, G_z;
  const Eigen::Vector2d h = model.Observe(x, l, &H_R, &H_L);
  auto observe = [&](const Eigen::VectorXd& d) {
    return Eigen::VectorXd(
        model.MeasurementDifference(model.Observe(x + d.head<3>(), l + d.tail<2>()), h));
  };
  Eigen::MatrixXd H(2, 5);
  H << H_R, H_L;
  EXPECT_TRUE(testing::MatricesNear(H, testing::NumericJacobian(observe, 5), tol)) << model.name();
  const Eigen::Vector2d g = model.Insert(x, z, &G_R, &G_z);
  auto insert = [&](const Eigen::VectorXd& d) {
    return Eigen::VectorXd(model.Insert(x + d.head<3>(), z + d.tail<2>()) - g);
  };
  Eigen::MatrixXd Gi(2, 5);
  Gi << G_R, G_z;
  EXPECT_TRUE(testing::MatricesNear(Gi, testing::NumericJacobian(insert, 5), tol)) << model.name();
  // Insert inverts Observe.
  EXPECT_TRUE(testing::MatricesNear(model.Observe(x, g), z, 1e-12)) << model.name();
}

TEST(SlamModel, AnalyticJacobiansMatchNumericOnes) {
  ExpectJacobiansMatch(*RangeBearingModel());
  ExpectJacobiansMatch(*LinearModel());
}

TEST(SlamModel, RangeBearingWrapsTheBearingAndTheHeading) {
  const SlamModel& m = *RangeBearingModel();
  EXPECT_NEAR(m.MeasurementDifference({1, 3.1}, {1, -3.1}).y(), 6.2 - 2 * kPi, 1e-12);
  EXPECT_NEAR(m.StateDifference({0, 0, 3.1}, {0, 0, -3.1}).z(), 6.2 - 2 * kPi, 1e-12);
  EXPECT_NEAR(LinearModel()->StateDifference({0, 0, 3.1}, {0, 0, -3.1}).z(), 6.2, 1e-12);
}

}  // namespace
}  // namespace fullslam
