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

void OnlineEstimator::ComputeInnovations(int landmark,
                                         const std::vector<Eigen::Vector2d>& z,
                                         const std::vector<Eigen::Matrix2d>& R,
                                         std::vector<Innovation>* out) const {
  out->resize(z.size());
  for (std::size_t i = 0; i < z.size(); ++i) (*out)[i] = ComputeInnovation(landmark, z[i], R[i]);
}

OnlineEstimator::OwnAssociation OnlineEstimator::CorrectAssociating(
    const std::vector<Eigen::Vector2d>& z,
    const std::vector<Eigen::Matrix2d>& /*R*/,
    const std::vector<std::vector<int>>& /*candidates*/,
    int /*max_new*/) {
  OwnAssociation none;
  none.landmark.assign(z.size(), -1);
  none.created.assign(z.size(), false);
  return none;
}

}  // namespace fullslam
