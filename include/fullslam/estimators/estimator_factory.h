// fullslam/estimators/estimator_factory.h
//
// One selector for the online estimators: the names the command line takes
// (`--estimator ekf|ukf|eif|seif|fastslam2`) and the one function that
// builds an estimator by kind with its options.
// Thread-safety: stateless functions; safe to call concurrently.
#ifndef FULLSLAM_ESTIMATORS_ESTIMATOR_FACTORY_H_
#define FULLSLAM_ESTIMATORS_ESTIMATOR_FACTORY_H_

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "fullslam/common/status.h"
#include "fullslam/ekf/ekf_slam.h"
#include "fullslam/estimators/eif_slam.h"
#include "fullslam/estimators/fastslam2.h"
#include "fullslam/estimators/online_estimator.h"
#include "fullslam/estimators/seif_slam.h"
#include "fullslam/estimators/ukf_slam.h"

namespace fullslam {

enum class EstimatorKind { kEkf, kUkf, kEif, kSeif, kFastSlam2 };

const char* ToString(EstimatorKind kind);
// Every kind, in the order above; their names joined by ", ".
const std::vector<EstimatorKind>& AllEstimatorKinds();
std::string EstimatorNames();
// "ekf" … "fastslam2"; anything else is an error that lists the valid names.
Result<EstimatorKind> EstimatorKindFromString(const std::string& name);

// The options of every estimator; `kind` picks the one built.
struct EstimatorOptions {
  EstimatorKind kind = EstimatorKind::kEkf;
  EkfSlam::Options ekf;
  UkfSlam::Options ukf;
  EifSlam::Options eif;
  SeifSlam::Options seif;
  FastSlam2::Options fastslam2;
};

std::unique_ptr<OnlineEstimator> MakeEstimator(const EstimatorOptions& options,
                                               const Pose2& start,
                                               const Eigen::Matrix3d& start_covariance);

}  // namespace fullslam

#endif  // FULLSLAM_ESTIMATORS_ESTIMATOR_FACTORY_H_
