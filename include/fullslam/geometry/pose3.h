// fullslam/geometry/pose3.h
//
// Pose3: a rigid motion of space, a unit quaternion q and a translation t.
// T_a_b * T_b_c = T_a_c. The tangent is (δt, δθ) ∈ R⁶ with
//   x ⊞ δ = (t + δt, q ⊗ Exp(δθ)),
// translation additive in the world, rotation perturbed on the right. Every
// Jacobian in this module and in the factors uses that tangent; the back end
// hands the same manifold to Ceres.
// Thread-safety: a value type; const methods are safe concurrently.
#ifndef FULLSLAM_GEOMETRY_POSE3_H_
#define FULLSLAM_GEOMETRY_POSE3_H_

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace fullslam {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

// Rotation vector → unit quaternion (exact, with a small-angle branch).
Eigen::Quaterniond QuaternionExp(const Eigen::Vector3d& rotation_vector);
// Unit quaternion → rotation vector of angle in [0, pi].
Eigen::Vector3d QuaternionLog(const Eigen::Quaterniond& q);
// [v]× such that [v]× w = v × w.
Eigen::Matrix3d Skew(const Eigen::Vector3d& v);

class Pose3 {
 public:
  Pose3() = default;
  // `rotation` is normalised; a zero quaternion is a caller bug.
  Pose3(const Eigen::Quaterniond& rotation, const Eigen::Vector3d& translation);
  static Pose3 Identity() { return Pose3(); }
  // From roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)), as GTSAM's EDGE3.
  static Pose3 FromRollPitchYaw(const Eigen::Vector3d& t, double roll, double pitch, double yaw);

  const Eigen::Quaterniond& rotation() const { return q_; }
  const Eigen::Vector3d& translation() const { return t_; }
  Eigen::Matrix3d rotation_matrix() const { return q_.toRotationMatrix(); }

  Pose3 Compose(const Pose3& other) const;
  Pose3 operator*(const Pose3& other) const { return Compose(other); }
  Pose3 Inverse() const;
  // between(a, b) = a⁻¹ ⊕ b.
  Pose3 Between(const Pose3& other) const;

  // p expressed in this frame: Rᵀ (p − t). J_q_pose: 3x6, J_q_p: 3x3.
  Eigen::Vector3d TransformTo(const Eigen::Vector3d& p,
                              Eigen::Matrix<double, 3, 6>* J_q_pose = nullptr,
                              Eigen::Matrix3d* J_q_p = nullptr) const;
  Eigen::Vector3d TransformFrom(const Eigen::Vector3d& p) const { return q_ * p + t_; }

  Pose3 Plus(const Vector6d& delta) const;
  Vector6d Minus(const Pose3& other) const;  // this ⊟ other.

 private:
  Eigen::Quaterniond q_ = Eigen::Quaterniond::Identity();
  Eigen::Vector3d t_ = Eigen::Vector3d::Zero();
};

}  // namespace fullslam

#endif  // FULLSLAM_GEOMETRY_POSE3_H_
