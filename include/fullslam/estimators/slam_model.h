// fullslam/estimators/slam_model.h
//
// The motion and sensor models every online estimator is written against
// (online_estimator.h): a robot state x = (x, y, θ), landmarks l ∈ R², a
// motion increment u ∈ SE(2) with covariance Q in its tangent (x, y, θ), and
// 2-D measurements with additive noise R. Two models:
//  - RangeBearingModel: the project's models (docs/design.md,
//    "Conventions"): x' = x ⊕ u, z = (‖l − t‖, bearing), bearing wrapped;
//  - LinearModel: x' = x + u (θ a random walk that nothing observes),
//    z = l − t (a world-frame offset). Every function is linear, so the
//    filters are exact on it and must agree with the full-SLAM marginal — the
//    world of the exactness tests.
// Jacobians are analytic (tested against numeric differentiation).
// Thread-safety: the models are immutable; safe to share between threads.
#ifndef FULLSLAM_ESTIMATORS_SLAM_MODEL_H_
#define FULLSLAM_ESTIMATORS_SLAM_MODEL_H_

#include <memory>

#include <Eigen/Core>

#include "fullslam/geometry/pose2.h"

namespace fullslam {

class SlamModel {
 public:
  using RobotJacobian = Eigen::Matrix<double, 2, 3>;

  virtual ~SlamModel() = default;
  virtual const char* name() const = 0;
  // x' = f(x, u); F = ∂f/∂x, G = ∂f/∂u (optional).
  virtual Eigen::Vector3d Move(const Eigen::Vector3d& x,
                               const Pose2& u,
                               Eigen::Matrix3d* F = nullptr,
                               Eigen::Matrix3d* G = nullptr) const = 0;
  // First-Estimates Jacobians (Huang et al. 2010): F rebuilt from the
  // propagated positions t̂_{k+1|k} − t̂_{k|k−1}; a no-op where F does not
  // depend on the estimate.
  virtual void FirstEstimatesMotionJacobian(const Eigen::Vector2d& previous_position,
                                            const Eigen::Vector3d& predicted,
                                            Eigen::Matrix3d* F) const = 0;
  // z = h(x, l); H_R = ∂h/∂x (2×3), H_L = ∂h/∂l (optional).
  virtual Eigen::Vector2d Observe(const Eigen::Vector3d& x,
                                  const Eigen::Vector2d& l,
                                  RobotJacobian* H_R = nullptr,
                                  Eigen::Matrix2d* H_L = nullptr) const = 0;
  // l = g(x, z), the inverse of h in l; G_R = ∂g/∂x, G_z = ∂g/∂z (optional).
  virtual Eigen::Vector2d Insert(const Eigen::Vector3d& x,
                                 const Eigen::Vector2d& z,
                                 RobotJacobian* G_R = nullptr,
                                 Eigen::Matrix2d* G_z = nullptr) const = 0;
  // z − h with the bearing wrapped (range–bearing) or plain (linear).
  virtual Eigen::Vector2d MeasurementDifference(const Eigen::Vector2d& z,
                                                const Eigen::Vector2d& h) const = 0;
  // a − b of robot states, the heading wrapped where it is an angle.
  virtual Eigen::Vector3d StateDifference(const Eigen::Vector3d& a,
                                          const Eigen::Vector3d& b) const = 0;
  // The state's canonical form (heading in (−π, π] where it is an angle).
  virtual Eigen::Vector3d Normalize(const Eigen::Vector3d& x) const = 0;
};

// Shared, immutable instances.
std::shared_ptr<const SlamModel> RangeBearingModel();
std::shared_ptr<const SlamModel> LinearModel();

}  // namespace fullslam

#endif  // FULLSLAM_ESTIMATORS_SLAM_MODEL_H_
