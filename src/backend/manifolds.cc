#include "backend/manifolds.h"

#include <Eigen/Geometry>

#include "fullslam/geometry/angle.h"
#include "fullslam/geometry/pose3.h"

namespace fullslam::internal {

bool Pose2Manifold::Plus(const double* x, const double* delta, double* x_plus_delta) const {
  x_plus_delta[0] = x[0] + delta[0];
  x_plus_delta[1] = x[1] + delta[1];
  x_plus_delta[2] = WrapAngle(x[2] + delta[2]);
  return true;
}

bool Pose2Manifold::PlusJacobian(const double* /*x*/, double* jacobian) const {
  Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(jacobian).setIdentity();
  return true;
}

bool Pose2Manifold::Minus(const double* y, const double* x, double* y_minus_x) const {
  y_minus_x[0] = y[0] - x[0];
  y_minus_x[1] = y[1] - x[1];
  y_minus_x[2] = WrapAngle(y[2] - x[2]);
  return true;
}

bool Pose2Manifold::MinusJacobian(const double* /*x*/, double* jacobian) const {
  Eigen::Map<Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(jacobian).setIdentity();
  return true;
}

namespace {
Eigen::Matrix<double, 4, 3> QuaternionPlusJacobian(const double* q) {
  const double x = q[0], y = q[1], z = q[2], w = q[3];
  Eigen::Matrix<double, 4, 3> j;
  j << w, -z, y,  //
      z, w, -x,   //
      -y, x, w,   //
      -x, -y, -z;
  return 0.5 * j;
}
}  // namespace

Eigen::Matrix<double, 3, 4> QuaternionLiftJacobian(const double* q_xyzw) {
  return 4.0 * QuaternionPlusJacobian(q_xyzw).transpose();
}

bool Pose3Manifold::Plus(const double* x, const double* delta, double* x_plus_delta) const {
  for (int i = 0; i < 3; ++i) x_plus_delta[i] = x[i] + delta[i];
  const Eigen::Map<const Eigen::Quaterniond> q(x + 3);
  Eigen::Map<Eigen::Quaterniond> out(x_plus_delta + 3);
  out = (q * QuaternionExp(Eigen::Vector3d(delta[3], delta[4], delta[5]))).normalized();
  return true;
}

bool Pose3Manifold::PlusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<Eigen::Matrix<double, 7, 6, Eigen::RowMajor>> j(jacobian);
  j.setZero();
  j.topLeftCorner<3, 3>().setIdentity();
  j.bottomRightCorner<4, 3>() = QuaternionPlusJacobian(x + 3);
  return true;
}

bool Pose3Manifold::Minus(const double* y, const double* x, double* y_minus_x) const {
  for (int i = 0; i < 3; ++i) y_minus_x[i] = y[i] - x[i];
  const Eigen::Map<const Eigen::Quaterniond> qy(y + 3), qx(x + 3);
  const Eigen::Vector3d d = QuaternionLog(qx.conjugate() * qy);
  for (int i = 0; i < 3; ++i) y_minus_x[3 + i] = d[i];
  return true;
}

bool Pose3Manifold::MinusJacobian(const double* x, double* jacobian) const {
  Eigen::Map<Eigen::Matrix<double, 6, 7, Eigen::RowMajor>> j(jacobian);
  j.setZero();
  j.topLeftCorner<3, 3>().setIdentity();
  j.bottomRightCorner<3, 4>() = QuaternionLiftJacobian(x + 3);
  return true;
}

}  // namespace fullslam::internal
