#include "fullslam/geometry/pose2.h"

#include <cmath>

namespace fullslam {

namespace {
// dR(θ)ᵀ/dθ, used wherever a vector is rotated into a pose's frame.
Eigen::Matrix2d RotationTransposeDerivative(double theta) {
  const double c = std::cos(theta), s = std::sin(theta);
  Eigen::Matrix2d d;
  d << -s, c, -c, -s;
  return d;
}
}  // namespace

Eigen::Matrix2d Pose2::rotation() const {
  const double c = std::cos(theta_), s = std::sin(theta_);
  Eigen::Matrix2d r;
  r << c, -s, s, c;
  return r;
}

Pose2 Pose2::Compose(const Pose2& other, Jacobian* J_c_a, Jacobian* J_c_b) const {
  const double c = std::cos(theta_), s = std::sin(theta_);
  if (J_c_a != nullptr) {
    // ∂(t_a + R_a t_b)/∂θ_a = dR_a/dθ t_b.
    *J_c_a << 1, 0, -s * other.x_ - c * other.y_,  //
        0, 1, c * other.x_ - s * other.y_,         //
        0, 0, 1;
  }
  if (J_c_b != nullptr) {
    *J_c_b << c, -s, 0,  //
        s, c, 0,         //
        0, 0, 1;
  }
  return Pose2(
      x_ + c * other.x_ - s * other.y_, y_ + s * other.x_ + c * other.y_, theta_ + other.theta_);
}

Pose2 Pose2::Inverse(Jacobian* J_inv) const {
  const double c = std::cos(theta_), s = std::sin(theta_);
  const double ix = -c * x_ - s * y_;
  const double iy = s * x_ - c * y_;
  if (J_inv != nullptr) {
    *J_inv << -c, -s, s * x_ - c * y_,  //
        s, -c, c * x_ + s * y_,         //
        0, 0, -1;
  }
  return Pose2(ix, iy, -theta_);
}

Pose2 Pose2::Between(const Pose2& other, Jacobian* J_d_a, Jacobian* J_d_b) const {
  // d = (R_aᵀ (t_b − t_a), θ_b − θ_a).
  const Eigen::Vector2d dt(other.x_ - x_, other.y_ - y_);
  const Eigen::Matrix2d Rt = rotation().transpose();
  if (J_d_a != nullptr) {
    J_d_a->setZero();
    J_d_a->topLeftCorner<2, 2>() = -Rt;
    J_d_a->block<2, 1>(0, 2) = RotationTransposeDerivative(theta_) * dt;
    (*J_d_a)(2, 2) = -1;
  }
  if (J_d_b != nullptr) {
    J_d_b->setZero();
    J_d_b->topLeftCorner<2, 2>() = Rt;
    (*J_d_b)(2, 2) = 1;
  }
  const Eigen::Vector2d t = Rt * dt;
  return Pose2(t.x(), t.y(), other.theta_ - theta_);
}

Eigen::Vector2d Pose2::TransformTo(const Eigen::Vector2d& p,
                                   Eigen::Matrix<double, 2, 3>* J_q_pose,
                                   Eigen::Matrix2d* J_q_p) const {
  const Eigen::Vector2d d(p.x() - x_, p.y() - y_);
  const Eigen::Matrix2d Rt = rotation().transpose();
  if (J_q_pose != nullptr) {
    J_q_pose->leftCols<2>() = -Rt;
    J_q_pose->col(2) = RotationTransposeDerivative(theta_) * d;
  }
  if (J_q_p != nullptr) *J_q_p = Rt;
  return Rt * d;
}

Eigen::Vector2d Pose2::TransformFrom(const Eigen::Vector2d& p) const {
  return rotation() * p + translation();
}

Pose2 Pose2::Plus(const Eigen::Vector3d& delta) const {
  return Pose2(x_ + delta.x(), y_ + delta.y(), theta_ + delta.z());
}

Eigen::Vector3d Pose2::Minus(const Pose2& other) const {
  return {x_ - other.x_, y_ - other.y_, WrapAngle(theta_ - other.theta_)};
}

Pose2 UnicycleIncrement(double v, double omega, double dt, Eigen::Matrix<double, 3, 2>* J_inc_u) {
  const double theta = omega * dt;
  double sx = 0, cy = 0, dsx = 0, dcy = 0;  // sin(θ)/ω, (1 − cos θ)/ω and their ∂/∂ω.
  if (std::abs(theta) < 1e-4) {
    // Taylor series to the order that keeps double precision at |θ| < 1e-4.
    sx = dt * (1 - theta * theta / 6);
    cy = dt * theta / 2 * (1 - theta * theta / 12);
    dsx = -dt * dt * theta / 3;
    dcy = dt * dt / 2 * (1 - theta * theta / 4);
  } else {
    const double s = std::sin(theta), c = std::cos(theta);
    sx = s / omega;
    cy = (1 - c) / omega;
    dsx = (c * theta - s) / (omega * omega);
    dcy = (s * theta - (1 - c)) / (omega * omega);
  }
  if (J_inc_u != nullptr) {
    *J_inc_u << sx, v * dsx,  //
        cy, v * dcy,          //
        0, dt;
  }
  return Pose2(v * sx, v * cy, theta);
}

}  // namespace fullslam
