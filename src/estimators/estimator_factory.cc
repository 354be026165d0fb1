#include "fullslam/estimators/estimator_factory.h"

namespace fullslam {

const char* ToString(EstimatorKind kind) {
  switch (kind) {
    case EstimatorKind::kEkf:
      return "ekf";
    case EstimatorKind::kUkf:
      return "ukf";
    case EstimatorKind::kEif:
      return "eif";
    case EstimatorKind::kSeif:
      return "seif";
    case EstimatorKind::kFastSlam2:
      return "fastslam2";
  }
  return "unknown";
}

const std::vector<EstimatorKind>& AllEstimatorKinds() {
  static const std::vector<EstimatorKind> kinds{EstimatorKind::kEkf,
                                                EstimatorKind::kUkf,
                                                EstimatorKind::kEif,
                                                EstimatorKind::kSeif,
                                                EstimatorKind::kFastSlam2};
  return kinds;
}

std::string EstimatorNames() {
  std::string out;
  for (EstimatorKind k : AllEstimatorKinds())
    out += (out.empty() ? "" : ", ") + std::string(ToString(k));
  return out;
}

Result<EstimatorKind> EstimatorKindFromString(const std::string& name) {
  for (EstimatorKind k : AllEstimatorKinds()) {
    if (name == ToString(k)) return k;
  }
  return Status::InvalidArgument("unknown estimator '" + name + "'; expected one of " +
                                 EstimatorNames());
}

std::unique_ptr<OnlineEstimator> MakeEstimator(const EstimatorOptions& options,
                                               const Pose2& start,
                                               const Eigen::Matrix3d& start_covariance) {
  switch (options.kind) {
    case EstimatorKind::kUkf:
      return std::make_unique<UkfSlam>(start, start_covariance, options.ukf);
    case EstimatorKind::kEif:
      return std::make_unique<EifSlam>(start, start_covariance, options.eif);
    case EstimatorKind::kSeif:
      return std::make_unique<SeifSlam>(start, start_covariance, options.seif);
    case EstimatorKind::kFastSlam2:
      return std::make_unique<FastSlam2>(start, start_covariance, options.fastslam2);
    case EstimatorKind::kEkf:
      break;
  }
  return std::make_unique<EkfSlam>(start, start_covariance, options.ekf);
}

}  // namespace fullslam
