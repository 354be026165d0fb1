#include "fullslam/geometry/pose3.h"

#include <gtest/gtest.h>

#include "testing/numeric_jacobian.h"

namespace fullslam {
namespace {

using testing::MatricesNear;

std::vector<Pose3> SamplePoses() {
  std::vector<Pose3> poses = {
      Pose3(),
      Pose3(QuaternionExp(Eigen::Vector3d(1e-8, 0, -1e-8)), Eigen::Vector3d(1e-8, 0, 0)),
      Pose3(QuaternionExp(Eigen::Vector3d(0, 0, 3.14159)), Eigen::Vector3d(1, 2, 3))};
  testing::TestRng rng(11);
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d w(rng.Uniform(-2, 2), rng.Uniform(-2, 2), rng.Uniform(-2, 2));
    const Eigen::Vector3d t(rng.Uniform(-10, 10), rng.Uniform(-10, 10), rng.Uniform(-10, 10));
    poses.emplace_back(QuaternionExp(w), t);
  }
  return poses;
}

TEST(Quaternion, ExpLogRoundTrip) {
  for (const Eigen::Vector3d& w : {Eigen::Vector3d(0, 0, 0),
                                   Eigen::Vector3d(1e-9, 2e-9, 0),
                                   Eigen::Vector3d(0.3, -0.2, 0.1),
                                   Eigen::Vector3d(0, 3.1, 0)}) {
    EXPECT_TRUE(MatricesNear(QuaternionLog(QuaternionExp(w)), w, 1e-12));
  }
}

TEST(Pose3, ComposeWithInverseIsIdentity) {
  for (const Pose3& a : SamplePoses()) {
    EXPECT_NEAR((a * a.Inverse()).Minus(Pose3()).norm(), 0, 1e-12);
  }
}

TEST(Pose3, BetweenIsInverseCompose) {
  const auto p = SamplePoses();
  for (std::size_t i = 0; i + 1 < p.size(); ++i) {
    EXPECT_NEAR((p[i] * p[i].Between(p[i + 1])).Minus(p[i + 1]).norm(), 0, 1e-11);
  }
}

TEST(Pose3, PlusMinusRoundTrip) {
  Vector6d d;
  d << 0.1, -0.2, 0.3, 0.2, -0.1, 0.05;
  for (const Pose3& a : SamplePoses()) EXPECT_TRUE(MatricesNear(a.Plus(d).Minus(a), d, 1e-12));
}

TEST(Pose3, RollPitchYawMatchesRzRyRx) {
  const Pose3 p = Pose3::FromRollPitchYaw(Eigen::Vector3d::Zero(), 0.1, 0.2, 0.3);
  const Eigen::Matrix3d R = (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(0.1, Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
  EXPECT_TRUE(MatricesNear(p.rotation_matrix(), R, 1e-12));
}

TEST(Pose3, TransformToJacobiansMatchNumeric) {
  const auto poses = SamplePoses();
  const Eigen::Vector3d p(1.5, -2, 0.5);
  for (const Pose3& a : poses) {
    Eigen::Matrix<double, 3, 6> J_pose;
    Eigen::Matrix3d J_p;
    a.TransformTo(p, &J_pose, &J_p);
    EXPECT_TRUE(MatricesNear(
        J_pose,
        testing::NumericJacobian(
            [&](const Eigen::VectorXd& d) { return Eigen::VectorXd(a.Plus(d).TransformTo(p)); }, 6),
        testing::JacobianTolerance()));
    EXPECT_TRUE(MatricesNear(
        J_p,
        testing::NumericJacobian(
            [&](const Eigen::VectorXd& d) { return Eigen::VectorXd(a.TransformTo(p + d)); }, 3),
        testing::JacobianTolerance()));
  }
}

TEST(Pose3DeathTest, ZeroQuaternionIsACallerBug) {
  EXPECT_DEATH(Pose3(Eigen::Quaterniond(0, 0, 0, 0), Eigen::Vector3d::Zero()), "quaternion norm");
}

}  // namespace
}  // namespace fullslam
