// fullslam/graph/factor_errors.h
//
// The error of each factor type, with its analytic Jacobians in the tangent
// of pose2.h / pose3.h. These are g2o's own error definitions (docs/design.md,
// "Conventions"), so χ² computed here compares directly with g2o's.
// The back end whitens them (r = U e, UᵀU = Ω); FactorChi2 gives eᵀ Ω e.
// Thread-safety: pure functions; safe to call concurrently (for a custom
// factor, as its function: custom_factor.h).
#ifndef FULLSLAM_GRAPH_FACTOR_ERRORS_H_
#define FULLSLAM_GRAPH_FACTOR_ERRORS_H_

#include <Eigen/Core>

#include "fullslam/geometry/pose2.h"
#include "fullslam/geometry/pose3.h"
#include "fullslam/graph/graph.h"

namespace fullslam {

// e = toVector(z⁻¹ ⊕ (xᵢ⁻¹ ⊕ xⱼ)), θ wrapped.
// With d = xᵢ⁻¹xⱼ: J_e_d = diag(R_zᵀ, 1) and the chain rule through Between.
Eigen::Vector3d BetweenPose2Error(const Pose2& x_i,
                                  const Pose2& x_j,
                                  const Pose2& z,
                                  Eigen::Matrix3d* J_e_xi = nullptr,
                                  Eigen::Matrix3d* J_e_xj = nullptr);

// E = z⁻¹ (xᵢ⁻¹ xⱼ); e = (t_E, vec(q_E)) with q_E's w made non-negative.
// Perturbing xⱼ: R_E → R_E Exp(δθ) so ∂vec/∂δθ = ½(w I + [v]×);
// perturbing xᵢ: R_E → R_E Exp(−R_Dᵀ δθ), t_D → t_D + [t_D]× δθ − R_iᵀ δt.
Vector6d BetweenPose3Error(const Pose3& x_i,
                           const Pose3& x_j,
                           const Pose3& z,
                           Matrix6d* J_e_xi = nullptr,
                           Matrix6d* J_e_xj = nullptr);

// e = R_xᵀ (l − t_x) − z.
Eigen::Vector2d PosePoint2Error(const Pose2& x,
                                const Eigen::Vector2d& l,
                                const Eigen::Vector2d& z,
                                Eigen::Matrix<double, 2, 3>* J_e_x = nullptr,
                                Eigen::Matrix2d* J_e_l = nullptr);

// x' = x ⊕ offset; e = R_x'ᵀ (l − t_x') − z. Under R ← R Exp(δθ):
// ∂e/∂δθ = [p]× R_oᵀ + R_oᵀ [t_o]×, p = R_x'ᵀ (l − t_x').
Eigen::Vector3d PosePoint3Error(const Pose3& x,
                                const Eigen::Vector3d& l,
                                const Pose3& offset,
                                const Eigen::Vector3d& z,
                                Eigen::Matrix<double, 3, 6>* J_e_x = nullptr,
                                Eigen::Matrix3d* J_e_l = nullptr);

// z = (r, φ); e = (‖d‖ − r, wrap(atan2(d_y, d_x) − θ − φ)), d = l − t.
// ∂‖d‖/∂l = dᵀ/‖d‖, ∂atan2/∂l = (−d_y, d_x)/‖d‖². A landmark on top of the
// pose (‖d‖ = 0) has no bearing: the Jacobian is set to zero there.
Eigen::Vector2d RangeBearingError(const Pose2& x,
                                  const Eigen::Vector2d& l,
                                  const Eigen::Vector2d& z,
                                  Eigen::Matrix<double, 2, 3>* J_e_x = nullptr,
                                  Eigen::Matrix2d* J_e_l = nullptr);

// The unwhitened error of `factor` at the graph's current values (its
// variables must exist and have estimates) and χ² = eᵀ Ω e. A custom factor's
// error is its whitened residual (NaN where it cannot be evaluated), χ² = ‖r‖².
Eigen::VectorXd FactorError(const Factor& factor, const Graph& graph);
double FactorChi2(const Factor& factor, const Graph& graph);
// Σ χ² over enabled factors whose variables all have estimates.
double TotalChi2(const Graph& graph);

}  // namespace fullslam

#endif  // FULLSLAM_GRAPH_FACTOR_ERRORS_H_
