#include "fullslam/geometry/pose3.h"

#include <cmath>
#include <limits>

#include "fullslam/common/check.h"

namespace fullslam {

Eigen::Quaterniond QuaternionExp(const Eigen::Vector3d& rotation_vector) {
  const double theta_sq = rotation_vector.squaredNorm();
  // Below ~1e-8 rad the Taylor expansion is exact in double precision and
  // avoids dividing by a vanishing angle (Sophus's small-angle branch).
  if (theta_sq < 1e-16) {
    Eigen::Quaterniond q(
        1.0, 0.5 * rotation_vector.x(), 0.5 * rotation_vector.y(), 0.5 * rotation_vector.z());
    return q.normalized();
  }
  const double theta = std::sqrt(theta_sq);
  const double half = 0.5 * theta;
  const double k = std::sin(half) / theta;
  return Eigen::Quaterniond(
      std::cos(half), k * rotation_vector.x(), k * rotation_vector.y(), k * rotation_vector.z());
}

Eigen::Vector3d QuaternionLog(const Eigen::Quaterniond& q_in) {
  Eigen::Quaterniond q = q_in;
  if (q.w() < 0.0) q.coeffs() = -q.coeffs();  // Shortest rotation.
  const double vec_norm = q.vec().norm();
  if (vec_norm < 1e-10) return 2.0 * q.vec() / q.w();
  const double angle = 2.0 * std::atan2(vec_norm, q.w());
  return angle / vec_norm * q.vec();
}

Eigen::Matrix3d Skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d s;
  s << 0, -v.z(), v.y(),  //
      v.z(), 0, -v.x(),   //
      -v.y(), v.x(), 0;
  return s;
}

Pose3::Pose3(const Eigen::Quaterniond& rotation, const Eigen::Vector3d& translation)
    : q_(rotation), t_(translation) {
  const double norm = q_.norm();
  FULLSLAM_CHECK(norm > 0.0 && std::isfinite(norm)) << "quaternion norm " << norm;
  // Idempotent: a quaternion already unit to rounding is kept bit for bit.
  if (std::abs(norm - 1.0) > 8 * std::numeric_limits<double>::epsilon()) q_.coeffs() /= norm;
}

Pose3 Pose3::FromRollPitchYaw(const Eigen::Vector3d& t, double roll, double pitch, double yaw) {
  const Eigen::Quaterniond q = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()) *
                               Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(roll, Eigen::Vector3d::UnitX());
  return Pose3(q, t);
}

Pose3 Pose3::Compose(const Pose3& other) const { return Pose3(q_ * other.q_, q_ * other.t_ + t_); }

Pose3 Pose3::Inverse() const {
  const Eigen::Quaterniond qi = q_.conjugate();
  return Pose3(qi, -(qi * t_));
}

Pose3 Pose3::Between(const Pose3& other) const {
  const Eigen::Quaterniond qi = q_.conjugate();
  return Pose3(qi * other.q_, qi * (other.t_ - t_));
}

Eigen::Vector3d Pose3::TransformTo(const Eigen::Vector3d& p,
                                   Eigen::Matrix<double, 3, 6>* J_q_pose,
                                   Eigen::Matrix3d* J_q_p) const {
  const Eigen::Matrix3d Rt = q_.toRotationMatrix().transpose();
  const Eigen::Vector3d q = Rt * (p - t_);
  if (J_q_pose != nullptr) {
    // t ← t + δt: −Rᵀ. R ← R Exp(δθ): Exp(−δθ) Rᵀ (p − t) ≈ q + [q]× δθ.
    J_q_pose->leftCols<3>() = -Rt;
    J_q_pose->rightCols<3>() = Skew(q);
  }
  if (J_q_p != nullptr) *J_q_p = Rt;
  return q;
}

Pose3 Pose3::Plus(const Vector6d& delta) const {
  return Pose3(q_ * QuaternionExp(delta.tail<3>()), t_ + delta.head<3>());
}

Vector6d Pose3::Minus(const Pose3& other) const {
  Vector6d d;
  d.head<3>() = t_ - other.t_;
  d.tail<3>() = QuaternionLog(other.q_.conjugate() * q_);
  return d;
}

}  // namespace fullslam
