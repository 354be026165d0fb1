#include "fullslam/estimators/online_estimator.h"

namespace fullslam {

void OnlineEstimator::PredictVelocity(
    double v, double omega, double dt, double var_v, double var_omega) {
  Eigen::Matrix<double, 3, 2> J;
  const Pose2 increment = UnicycleIncrement(v, omega, dt, &J);
  PredictOdometry(increment, J * Eigen::Vector2d(var_v, var_omega).asDiagonal() * J.transpose());
}

OnlineEstimator::Innovation OnlineEstimator::Update(int landmark,
                                                    const Eigen::Vector2d& z,
                                                    const Eigen::Matrix2d& R) {
  const Innovation innovation = ComputeInnovation(landmark, z, R);
  UpdateBatch({landmark}, {z}, {R});
  return innovation;
}

}  // namespace fullslam
