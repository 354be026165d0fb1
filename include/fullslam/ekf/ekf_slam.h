// fullslam/ekf/ekf_slam.h
//
// EKF-SLAM (docs/design.md, "Conventions"): state x = [R, L₁ … Lₙ] with R = (x, y, θ)
// and Lᵢ = (x, y), covariance P. What it promises:
//  - prediction touches only R, P_RR and P_RM: O(n);
//  - P is stored as its block lower triangle (the robot's 3×3 block and
//    each landmark's 2×2 blocks on and below the block diagonal; the other
//    half is never written or read), so a correction streams half of P;
//  - a correction needs only the R and Lᵢ columns of P for PHᵀ and applies
//    P ← P − (PHᵀ) S⁻¹ (PHᵀ)ᵀ as the symmetric downdate P ← P − U Uᵀ with
//    U = PHᵀ C⁻ᵀ, S = C Cᵀ: one pass over the stored half of P, O(n²); P is
//    symmetric by construction (covariance() mirrors it, and the diagonal
//    blocks, stored whole, see the same operations in both triangles);
//  - map insertion appends L = g(R, z) with P_LL = G_R P_RR G_Rᵀ + G_z R G_zᵀ,
//    P_Lx = G_R P_Rx: O(n);
//  - never a dense Jacobian of the whole state nor an n×n product; memory
//    O(n²); storage grows by doubling, so once the state has grown no step
//    allocates on the heap;
//  - First-Estimates Jacobians (Huang, Mourikis & Roumeliotis, 2010) as a
//    runtime switch: the propagation Jacobian uses the propagated robot
//    positions (t̂_{k+1|k} − t̂_{k|k−1}) and the measurement Jacobians the
//    robot pose predicted for this scan and each landmark's first estimate,
//    so the filter does not gain spurious information along the
//    unobservable directions; innovations still use the current estimate.
// The motion and sensor models are Options::model (estimators/slam_model.h;
// the range–bearing one by default), so the same filter is the Kalman filter
// of the linear world in the exactness tests; it implements the online
// estimator interface (estimators/online_estimator.h).
// Thread-safety: none; one EkfSlam per thread. The const methods write
// nothing (the work space belongs to the updates), so they are safe
// concurrently while no thread modifies the filter.
#ifndef FULLSLAM_EKF_EKF_SLAM_H_
#define FULLSLAM_EKF_EKF_SLAM_H_

#include <memory>
#include <vector>

#include <Eigen/Core>

#include "fullslam/estimators/online_estimator.h"
#include "fullslam/estimators/slam_model.h"
#include "fullslam/geometry/pose2.h"

namespace fullslam {

class EkfSlam final : public OnlineEstimator {
 public:
  struct Options {
    // First-Estimates Jacobians (see above): on by default — the filter is
    // markedly more consistent with them (known associations on
    // data/sim_victoria.log: pose NEES 40.6 without, 5.3 with), and its
    // association gates rely on that.
    bool fej = true;
    // The motion and sensor models; null: RangeBearingModel().
    std::shared_ptr<const SlamModel> model;
  };

  EkfSlam(const Pose2& start, const Eigen::Matrix3d& start_covariance, Options options);

  // x_R ← x_R ⊕ u, u an increment in the robot frame with covariance Q.
  const char* name() const override { return "ekf"; }
  void PredictOdometry(const Pose2& increment, const Eigen::Matrix3d& Q) override;
  // Marks the start of a scan: FEJ linearises this scan's corrections at the
  // robot pose predicted for it.
  void BeginScan() override;

  Innovation ComputeInnovation(int landmark,
                               const Eigen::Vector2d& z,
                               const Eigen::Matrix2d& R) const override;
  // Joint innovation of several (landmark, z, R) triples: ν stacked, S (2m×2m).
  void ComputeJointInnovation(const std::vector<int>& landmarks,
                              const std::vector<Eigen::Vector2d>& z,
                              const std::vector<Eigen::Matrix2d>& R,
                              Eigen::VectorXd* nu,
                              Eigen::MatrixXd* S) const override;

  // One correction; returns its innovation (NIS = mahalanobis2).
  Innovation Update(int landmark, const Eigen::Vector2d& z, const Eigen::Matrix2d& R) override;
  // All pairs at once (one pass over P for the whole scan); R[a] is the
  // covariance of z[a].
  void UpdateBatch(const std::vector<int>& landmarks,
                   const std::vector<Eigen::Vector2d>& z,
                   const std::vector<Eigen::Matrix2d>& R) override;
  // Appends a landmark from observation z; returns its index.
  int AddLandmark(const Eigen::Vector2d& z, const Eigen::Matrix2d& R) override;
  // Removes landmark `index` (later indices shift down by one). O(n²).
  void RemoveLandmark(int index) override;

  Pose2 pose() const override { return Pose2(x_[0], x_[1], x_[2]); }
  Eigen::Matrix3d pose_covariance() const override { return P_.topLeftCorner<3, 3>(); }
  int num_landmarks() const override { return (dim_ - 3) / 2; }
  Eigen::Vector2d landmark(int i) const override { return x_.segment<2>(3 + 2 * i); }
  Eigen::Matrix2d landmark_covariance(int i) const override {
    return P_.block<2, 2>(3 + 2 * i, 3 + 2 * i);
  }
  // The full state and covariance (views of dimension 3 + 2n).
  Eigen::VectorXd state() const { return x_.head(dim_); }
  Eigen::MatrixXd covariance() const {
    return P_.topLeftCorner(dim_, dim_).selfadjointView<Eigen::Lower>();
  }
  // True when the state, the robot's rows of P and P's diagonal are all
  // finite: O(n). Every step writes the robot's rows (prediction) or the
  // diagonal (a correction, whose P ← P − U Uᵀ carries any non-finite entry
  // of U onto it; insertion writes the new landmark's rows and diagonal), so
  // a non-finite step is caught without an O(n²) scan of P.
  bool IsFinite() const override;
  // The listed landmarks' blocks of P, from the stored triangle.
  Eigen::MatrixXd JointLandmarkCovariance(const std::vector<int>& landmarks) const override;
  // Largest |P(i,j) − P(j,i)| inside the diagonal blocks (the only part
  // stored in both triangles), for tests.
  double Asymmetry() const;
  const Options& options() const { return options_; }

 private:
  void Reserve(int dim);
  // H_R (2×3) and H_L (2×2) of landmark i, at the current or first estimates.
  void MeasurementJacobians(int landmark,
                            Eigen::Matrix<double, 2, 3>* H_R,
                            Eigen::Matrix2d* H_L) const;
  // First row of the block holding column j: the stored part of column j.
  static int BlockStart(int j) { return j < 3 ? 0 : 3 + 2 * ((j - 3) / 2); }
  // The 2×2 block (la, lb) of P (la, lb: first rows of two landmarks),
  // from whichever triangle stores it.
  Eigen::Matrix2d LandmarkBlock(int la, int lb) const;
  // W = P(:, R) H_Rᵀ + P(:, l) H_Lᵀ (dim × 2) from the stored half.
  void CrossColumns(int l,
                    const Eigen::Matrix<double, 2, 3>& H_R,
                    const Eigen::Matrix2d& H_L,
                    Eigen::Ref<Eigen::MatrixXd> W) const;
  // P ← P − U Uᵀ over the stored half of the active block, column by column.
  void SymmetricDowndate(const Eigen::Ref<const Eigen::MatrixXd>& U);

  Options options_;
  int dim_ = 3;
  Eigen::VectorXd x_;
  // Capacity × capacity; the active block is dim_ × dim_, of which the
  // block lower triangle is stored (see above).
  Eigen::MatrixXd P_;
  // First estimates (FEJ): landmark positions at insertion, robot positions.
  Eigen::VectorXd first_landmarks_;
  Eigen::Vector2d previous_predicted_position_ = Eigen::Vector2d::Zero();
  Pose2 scan_pose_;  // The robot pose predicted for the current scan.
  // Work space reused by every correction (no allocation per step).
  Eigen::MatrixXd work_;  // Capacity × 2.
  Eigen::MatrixXd work_batch_;
};

}  // namespace fullslam

#endif  // FULLSLAM_EKF_EKF_SLAM_H_
