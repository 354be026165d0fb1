// fullslam/estimators/seif_slam.h
//
// The sparse extended information filter (Thrun, Liu, Koller, Ng,
// Ghahramani & Durrant-Whyte, "Simultaneous localization and mapping with
// sparse extended information filters", IJRR 2004). The information matrix
// Ω over [R, L₁ … Lₙ] is block-sparse: the robot is linked only to the
// active landmarks (at most `max_active_landmarks`), landmarks to the
// landmarks they were active with. What it promises:
//  - prediction: the EIF's exact information-form prediction restricted to
//    [R, active] — the only blocks it changes: O(k²) for k active;
//  - correction: Ω and ξ gain Hᵀ R⁻¹ H and Hᵀ R⁻¹ (ν + H μ) on [R, L_j]: O(1);
//    the observed landmarks become active;
//  - sparsification (the paper's eq. 31–35): when more than
//    `max_active_landmarks` are active, the ones observed longest ago are
//    deactivated — the robot's links to them removed by the approximation
//    p(R, m₀, m⁺ | m⁻ = 0) ≈ p(R | m⁺, m⁻ = 0) p(m₀, m⁺ | m⁻ = 0) — O(k³);
//    ξ̃ = ξ + (Ω̃ − Ω) μ, so μ stays the fixed point;
//  - mean recovery by relaxation: after each correction, block Gauss–Seidel
//    on the robot, the active landmarks and `relaxation_landmarks` others in
//    turn (all of them over time): O(k + r) per scan, amortised;
//  - covariances: Thrun's local recovery — the requested blocks of
//    (Ω_BB)⁻¹ over the Markov blanket B of the robot and the landmarks asked
//    about (conditioning on the rest at its mean: optimistic), O(|B|³) — or,
//    with `exact_recovery`, μ = Ω⁻¹ξ and P = Ω⁻¹ by a dense factorisation
//    after every correction (O(n³); the prediction's P' = A P Aᵀ + Q̃ is
//    exact), so the sparsification's own effect can be measured apart from
//    the recovery's.
// Without sparsification (max_active_landmarks = 0) and with exact recovery
// it is the EIF (tested).
// Thread-safety: none; const methods are safe concurrently while no thread
// modifies the filter.
#ifndef FULLSLAM_ESTIMATORS_SEIF_SLAM_H_
#define FULLSLAM_ESTIMATORS_SEIF_SLAM_H_

#include <memory>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "fullslam/estimators/dense_gaussian.h"
#include "fullslam/estimators/online_estimator.h"
#include "fullslam/estimators/slam_model.h"

namespace fullslam {

class SeifSlam final : public OnlineEstimator {
 public:
  struct Options {
    // Most landmarks linked to the robot; 0: no sparsification (the EIF).
    int max_active_landmarks = 12;
    // Passive landmarks relaxed per correction, in turn.
    int relaxation_landmarks = 20;
    // Dense exact mean and covariance recovery after each correction.
    bool exact_recovery = false;
    std::shared_ptr<const SlamModel> model;  // Null: RangeBearingModel().
  };

  // start_covariance must be positive definite.
  SeifSlam(const Pose2& start, const Eigen::Matrix3d& start_covariance, Options options);

  const char* name() const override { return "seif"; }
  void PredictOdometry(const Pose2& increment, const Eigen::Matrix3d& Q) override;
  void BeginScan() override { ++scan_; }
  Innovation ComputeInnovation(int landmark,
                               const Eigen::Vector2d& z,
                               const Eigen::Matrix2d& R) const override;
  // One local recovery of [robot, landmark] for all the observations.
  void ComputeInnovations(int landmark,
                          const std::vector<Eigen::Vector2d>& z,
                          const std::vector<Eigen::Matrix2d>& R,
                          std::vector<Innovation>* out) const override;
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

  Pose2 pose() const override { return Pose2::FromVector(mu_.head<3>()); }
  Eigen::Matrix3d pose_covariance() const override;
  int num_landmarks() const override { return static_cast<int>(ll_.size()); }
  Eigen::Vector2d landmark(int i) const override { return mu_.segment<2>(3 + 2 * i); }
  Eigen::Matrix2d landmark_covariance(int i) const override;
  Eigen::MatrixXd JointLandmarkCovariance(const std::vector<int>& landmarks) const override;
  bool IsFinite() const override;

  // Ω and ξ assembled densely (3 + 2n), the active landmarks, for tests.
  Eigen::MatrixXd information_matrix() const;
  Eigen::VectorXd information_vector() const { return xi_; }
  const std::vector<int>& active() const { return active_; }
  // Block Gauss–Seidel sweeps over every block (tests: the relaxation
  // converges to Ω⁻¹ ξ).
  void Relax(int sweeps);

 private:
  // A list of blocks: −1 the robot, j ≥ 0 landmark j.
  using Blocks = std::vector<int>;
  static int BlockSize(int b) { return b < 0 ? 3 : 2; }
  static int Offset(int b) { return b < 0 ? 0 : 3 + 2 * b; }
  Eigen::MatrixXd Gather(const Blocks& blocks) const;
  void ScatterAdd(const Blocks& blocks, const Eigen::MatrixXd& delta);
  Eigen::Matrix2d* FindLink(int i, int j);
  const Eigen::Matrix2d* FindLink(int i, int j) const;
  void AddLink(int i, int j, const Eigen::Matrix2d& block);  // Ω(i, j) += block.
  Eigen::VectorXd GatherMean(const Blocks& blocks) const;
  void AddToXi(const Blocks& blocks, const Eigen::VectorXd& delta);
  // The robot's mean set to `robot` (unwrapped), then wrapped with ξ kept
  // consistent: ξ += Ω_·R (wrapped − robot).
  void SetRobotMean(const Eigen::Vector3d& robot);
  void AddObservationInformation(int landmark,
                                 const Eigen::Vector2d& nu,
                                 const Eigen::Matrix2d& R,
                                 const Eigen::Matrix<double, 2, 3>& H_R,
                                 const Eigen::Matrix2d& H_L);
  void Activate(int landmark);
  void Sparsify();
  void RelaxBlock(int block);
  void RelaxAfterUpdate();
  void RecoverExactly();
  // The covariance of `wanted` (blocks) by local or exact recovery.
  Eigen::MatrixXd Covariance(const Blocks& wanted) const;
  Blocks MarkovBlanket(const Blocks& wanted) const;

  Options options_;
  Eigen::Matrix3d rr_;                                               // Ω_RR.
  std::vector<Eigen::Matrix<double, 3, 2>> rl_;                      // Ω_RL (zero unless active).
  std::vector<Eigen::Matrix2d> ll_;                                  // Ω_LL diagonal blocks.
  std::vector<std::vector<std::pair<int, Eigen::Matrix2d>>> links_;  // Ω(i, j), j ≠ i.
  std::vector<int> active_;
  std::vector<char> is_active_;
  std::vector<long> last_seen_;
  Eigen::VectorXd xi_, mu_;
  long scan_ = 0;
  int relax_next_ = 0;
  DenseGaussian exact_;  // exact_recovery: μ and P = Ω⁻¹.
};

}  // namespace fullslam

#endif  // FULLSLAM_ESTIMATORS_SEIF_SLAM_H_
