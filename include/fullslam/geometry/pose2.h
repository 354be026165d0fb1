// fullslam/geometry/pose2.h
//
// Pose2: a rigid motion of the plane, (x, y, theta) with theta wrapped to
// (-pi, pi]. T_a_b * T_b_c = T_a_c. The tangent space used by Plus/Minus and
// by every Jacobian is additive in (x, y, theta), theta wrapped; this is the
// manifold the back end hands to Ceres.
//
// Optional Jacobian outputs default to none: pass a pointer to pay for them.
// Thread-safety: a value type; const methods are safe concurrently.
#ifndef FULLSLAM_GEOMETRY_POSE2_H_
#define FULLSLAM_GEOMETRY_POSE2_H_

#include <Eigen/Core>

#include "fullslam/geometry/angle.h"

namespace fullslam {

class Pose2 {
 public:
  using Jacobian = Eigen::Matrix3d;

  Pose2() = default;
  Pose2(double x, double y, double theta_rad) : x_(x), y_(y), theta_(WrapAngle(theta_rad)) {}
  static Pose2 Identity() { return Pose2(); }
  static Pose2 FromVector(const Eigen::Vector3d& v) { return Pose2(v.x(), v.y(), v.z()); }

  double x() const { return x_; }
  double y() const { return y_; }
  double theta() const { return theta_; }
  Eigen::Vector2d translation() const { return {x_, y_}; }
  Eigen::Matrix2d rotation() const;
  Eigen::Vector3d ToVector() const { return {x_, y_, theta_}; }

  // this ⊕ other. J_c_a = ∂(a⊕b)/∂a, J_c_b = ∂(a⊕b)/∂b in the additive tangent.
  Pose2 Compose(const Pose2& other, Jacobian* J_c_a = nullptr, Jacobian* J_c_b = nullptr) const;
  Pose2 operator*(const Pose2& other) const { return Compose(other); }
  Pose2 Inverse(Jacobian* J_inv = nullptr) const;
  // between(a, b) = a⁻¹ ⊕ b: b expressed in a's frame.
  Pose2 Between(const Pose2& other, Jacobian* J_d_a = nullptr, Jacobian* J_d_b = nullptr) const;

  // p expressed in this frame: R⁻¹ (p − t). J_q_pose: 2x3, J_q_p: 2x2.
  Eigen::Vector2d TransformTo(const Eigen::Vector2d& p,
                              Eigen::Matrix<double, 2, 3>* J_q_pose = nullptr,
                              Eigen::Matrix2d* J_q_p = nullptr) const;
  // p (given in this frame) in the world: R p + t.
  Eigen::Vector2d TransformFrom(const Eigen::Vector2d& p) const;

  // Box-plus and box-minus of the manifold: (x+dx, y+dy, wrap(θ+dθ)).
  Pose2 Plus(const Eigen::Vector3d& delta) const;
  Eigen::Vector3d Minus(const Pose2& other) const;  // this ⊟ other.

 private:
  double x_ = 0.0;
  double y_ = 0.0;
  double theta_ = 0.0;
};

// The motion of a unicycle driven at speed v [m/s] and turn rate ω [rad/s]
// for dt [s], as an increment in its frame at the start:
// (v sin(ωdt)/ω, v (1 − cos(ωdt))/ω, ωdt), with a series branch for small ωdt.
// J_inc_u = ∂increment/∂(v, ω).
Pose2 UnicycleIncrement(double v,
                        double omega,
                        double dt,
                        Eigen::Matrix<double, 3, 2>* J_inc_u = nullptr);

}  // namespace fullslam

#endif  // FULLSLAM_GEOMETRY_POSE2_H_
