// Ceres manifolds for the pose tangents of pose2.h and pose3.h.
#ifndef FULLSLAM_SRC_BACKEND_MANIFOLDS_H_
#define FULLSLAM_SRC_BACKEND_MANIFOLDS_H_

#include <ceres/manifold.h>
#include <Eigen/Core>

namespace fullslam::internal {

// (x, y, θ) ⊞ δ = (x + δx, y + δy, wrap(θ + δθ)); PlusJacobian = I.
class Pose2Manifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 3; }
  int TangentSize() const override { return 3; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  bool PlusJacobian(const double* x, double* jacobian) const override;
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  bool MinusJacobian(const double* x, double* jacobian) const override;
};

// [t, q(x y z w)] ⊞ (δt, δθ) = [t + δt, q ⊗ Exp(δθ)].
// PlusJacobian = diag(I₃, P_q), P_q = ½ [w I + [v]× ; −vᵀ], P_qᵀ P_q = ¼ I.
class Pose3Manifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 7; }
  int TangentSize() const override { return 6; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override;
  bool PlusJacobian(const double* x, double* jacobian) const override;
  bool Minus(const double* y, const double* x, double* y_minus_x) const override;
  bool MinusJacobian(const double* x, double* jacobian) const override;
};

// 4 P_qᵀ (3×4): the left inverse of the quaternion block of PlusJacobian.
// A Jacobian J_θ in the tangent becomes J_θ · 4P_qᵀ in ambient coordinates,
// so that Ceres's product with PlusJacobian gives J_θ back.
Eigen::Matrix<double, 3, 4> QuaternionLiftJacobian(const double* q_xyzw);

}  // namespace fullslam::internal

#endif  // FULLSLAM_SRC_BACKEND_MANIFOLDS_H_
