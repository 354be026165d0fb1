// fullslam/estimators/ukf_slam.h
//
// UKF-SLAM: the state and covariance of EKF-SLAM (a DenseGaussian over
// [R, L₁ … Lₙ]), with every Jacobian replaced by the scaled unscented
// transform of the same models (estimators/slam_model.h):
//  - prediction: sigma points of the augmented [R, w] (w the increment's
//    noise, covariance Q), 13 of them; P_R'M = C_R'R P_RR⁻¹ P_RM, the exact
//    unscented cross-covariance for sigma points drawn with the robot first
//    in a Cholesky ordering, so only the robot's rows change: O(n);
//  - correction of m observations: sigma points of [R, L_j…] (3 + 2m dims);
//    the whole state's cross-covariance P_xz = P_xa P_aa⁻¹ P_az (again the
//    exact unscented one), then the symmetric downdate P ← P − U Uᵀ: O(n²);
//  - insertion: sigma points of [R, v] (v the measurement noise), the new
//    landmark's cross-covariance from the same regression: O(n).
// On a linear model every step is the Kalman filter's (tested to 1e-9).
// Requires P_RR positive definite (a start covariance > 0).
// Thread-safety: none; const methods are safe concurrently while no thread
// modifies the filter.
#ifndef FULLSLAM_ESTIMATORS_UKF_SLAM_H_
#define FULLSLAM_ESTIMATORS_UKF_SLAM_H_

#include <memory>
#include <vector>

#include <Eigen/Core>

#include "fullslam/estimators/dense_gaussian.h"
#include "fullslam/estimators/online_estimator.h"
#include "fullslam/estimators/slam_model.h"

namespace fullslam {

class UkfSlam final : public OnlineEstimator {
 public:
  struct Options {
    // The scaled unscented transform's parameters; the defaults (λ = 0)
    // give positive weights, so covariances stay positive semi-definite.
    double alpha = 1.0;
    double beta = 2.0;
    double kappa = 0.0;
    std::shared_ptr<const SlamModel> model;  // Null: RangeBearingModel().
  };

  UkfSlam(const Pose2& start, const Eigen::Matrix3d& start_covariance, Options options);

  const char* name() const override { return "ukf"; }
  void PredictOdometry(const Pose2& increment, const Eigen::Matrix3d& Q) override;
  void BeginScan() override {}
  Innovation ComputeInnovation(int landmark,
                               const Eigen::Vector2d& z,
                               const Eigen::Matrix2d& R) const override;
  void ComputeJointInnovation(const std::vector<int>& landmarks,
                              const std::vector<Eigen::Vector2d>& z,
                              const std::vector<Eigen::Matrix2d>& R,
                              Eigen::VectorXd* nu,
                              Eigen::MatrixXd* S) const override;
  void UpdateBatch(const std::vector<int>& landmarks,
                   const std::vector<Eigen::Vector2d>& z,
                   const std::vector<Eigen::Matrix2d>& R) override;
  int AddLandmark(const Eigen::Vector2d& z, const Eigen::Matrix2d& R) override;
  void RemoveLandmark(int index) override { state_.Remove(index); }

  Pose2 pose() const override { return Pose2::FromVector(state_.x().head<3>()); }
  Eigen::Matrix3d pose_covariance() const override { return state_.P().topLeftCorner<3, 3>(); }
  int num_landmarks() const override { return state_.num_landmarks(); }
  Eigen::Vector2d landmark(int i) const override { return state_.x().segment<2>(3 + 2 * i); }
  Eigen::Matrix2d landmark_covariance(int i) const override {
    return state_.P().block<2, 2>(3 + 2 * i, 3 + 2 * i);
  }
  Eigen::MatrixXd JointLandmarkCovariance(const std::vector<int>& landmarks) const override {
    return state_.Gather(state_.Indices(landmarks, false));
  }
  bool IsFinite() const override { return state_.IsFinite(); }
  const DenseGaussian& gaussian() const { return state_; }

 private:
  // The unscented transform of h over [R, L_j…]: predicted z̄ (2m),
  // P_zz (no noise) and P_az (a = [R, L_j…]).
  struct Predicted {
    Eigen::VectorXd z;
    Eigen::MatrixXd P_zz, P_az;
    std::vector<int> indices;  // Of a in the state.
  };
  Predicted PredictMeasurements(const std::vector<int>& landmarks) const;

  Options options_;
  DenseGaussian state_;
};

}  // namespace fullslam

#endif  // FULLSLAM_ESTIMATORS_UKF_SLAM_H_
