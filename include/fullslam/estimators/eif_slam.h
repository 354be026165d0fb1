// fullslam/estimators/eif_slam.h
//
// The extended information filter (Thrun, Burgard & Fox, "Probabilistic
// Robotics", ch. 3.5, on the SLAM state): the information matrix Ω = P⁻¹
// and vector ξ = Ω μ over [R, L₁ … Lₙ], dense, are what the filter updates;
// the mean μ and the covariance P are recovered from them exactly.
//  - prediction in information form: Ψ = A⁻ᵀ Ω A⁻¹ (A = diag(F, I): only the
//    robot's rows change) and Ω' = Ψ − Ψ_R Q̃ (I + Ψ_RR Q̃)⁻¹ Ψ_Rᵀ with
//    Q̃ = G Q Gᵀ (Woodbury, valid for a singular Q̃): a rank-3 downdate of the
//    dense Ω, O(n²); ξ' = Ω' μ', μ' = f(μ). The covariance needs no
//    recovery after a prediction: P' = A P Aᵀ + Q̃ is Ω'⁻¹ (O(n));
//  - correction: Ω += Hᵀ R⁻¹ H, ξ += Hᵀ R⁻¹ (ν + H μ) — O(1) — then the
//    exact recovery μ = Ω⁻¹ ξ, P = Ω⁻¹ by a dense Cholesky factorisation:
//    O(n³) per scan, the price of the information form with a dense Ω;
//  - insertion: a landmark with no information, then its observation's
//    information; the covariance's new rows follow in closed form (O(n));
//  - removal marginalises the landmark out of Ω (a Schur complement, O(n²)).
// Linearisation at the recovered mean (no first estimates): on a linear
// model it is the Kalman filter (tested to 1e-9 against the graph).
// Thread-safety: none; const methods are safe concurrently while no thread
// modifies the filter.
#ifndef FULLSLAM_ESTIMATORS_EIF_SLAM_H_
#define FULLSLAM_ESTIMATORS_EIF_SLAM_H_

#include <memory>
#include <vector>

#include <Eigen/Core>

#include "fullslam/estimators/dense_gaussian.h"
#include "fullslam/estimators/online_estimator.h"
#include "fullslam/estimators/slam_model.h"

namespace fullslam {

class EifSlam final : public OnlineEstimator {
 public:
  struct Options {
    std::shared_ptr<const SlamModel> model;  // Null: RangeBearingModel().
  };

  // start_covariance must be positive definite (its inverse is Ω's start).
  EifSlam(const Pose2& start, const Eigen::Matrix3d& start_covariance, Options options);

  const char* name() const override { return "eif"; }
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
  void RemoveLandmark(int index) override;

  Pose2 pose() const override { return Pose2::FromVector(recovered_.x().head<3>()); }
  Eigen::Matrix3d pose_covariance() const override { return recovered_.P().topLeftCorner<3, 3>(); }
  int num_landmarks() const override { return recovered_.num_landmarks(); }
  Eigen::Vector2d landmark(int i) const override { return recovered_.x().segment<2>(3 + 2 * i); }
  Eigen::Matrix2d landmark_covariance(int i) const override {
    return recovered_.P().block<2, 2>(3 + 2 * i, 3 + 2 * i);
  }
  Eigen::MatrixXd JointLandmarkCovariance(const std::vector<int>& landmarks) const override {
    return recovered_.Gather(recovered_.Indices(landmarks, false));
  }
  bool IsFinite() const override { return recovered_.IsFinite() && information_.IsFinite(); }

  // Ω and ξ (dimension 3 + 2n), for tests.
  Eigen::MatrixXd information_matrix() const;
  Eigen::VectorXd information_vector() const;

 private:
  // Adds Hᵀ R⁻¹ H and Hᵀ R⁻¹ (ν + H μ) of one observation of `landmark`.
  void AddObservationInformation(int landmark,
                                 const Eigen::Vector2d& nu,
                                 const Eigen::Matrix2d& R,
                                 const Eigen::Matrix<double, 2, 3>& H_R,
                                 const Eigen::Matrix2d& H_L);
  // μ = Ω⁻¹ ξ and P = Ω⁻¹ (dense Cholesky), the heading wrapped (ξ re-formed).
  void Recover();

  Options options_;
  DenseGaussian information_;  // x(): ξ, P(): Ω.
  DenseGaussian recovered_;    // x(): μ, P(): Ω⁻¹.
};

}  // namespace fullslam

#endif  // FULLSLAM_ESTIMATORS_EIF_SLAM_H_
