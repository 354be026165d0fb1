// fullslam/estimators/fastslam2.h
//
// FastSLAM 2.0 (Montemerlo, Thrun, Koller & Wegbreit, IJCAI 2003): a
// Rao-Blackwellised particle filter — M particles, each a robot pose and a
// map of independent landmark EKFs given that particle's path.
//  - prediction: each particle's pose is kept as a Gaussian N(x_p, Σ_p)
//    propagated through the motion model (O(M)); it is sampled when the
//    scan's observations arrive, so several motion steps between scans are
//    one proposal;
//  - correction (known data association from the caller): the proposal is
//    N(x_p, Σ_p) refined by the scan's observations one after another
//    against the particle's landmarks (Kalman form, so Σ_p = 0 is fine); the
//    pose is drawn from it, each observed landmark's EKF is updated at the
//    drawn pose, and the weight multiplies by the observations' likelihood
//    N(ν; 0, H_R Σ_p H_Rᵀ + H_L Σ_l H_Lᵀ + R) (chained);
//  - resampling (systematic) when the effective sample size 1/Σw² falls
//    below `resample_threshold`·M;
//  - maps are persistent binary trees shared between particles
//    (copy-on-write): copying a particle is O(1), changing one landmark
//    copies its path, O(log n); a step costs O(M·m·log n) for m
//    observations;
//  - the estimate the front end sees (pose, landmarks, innovations) is the
//    particle mixture's mean and covariance, moment-matched (O(M log n)
//    per landmark asked about).
// Deterministic for a given `seed`.
// Thread-safety: none; const methods are safe concurrently while no thread
// modifies the filter (maps are immutable once built).
#ifndef FULLSLAM_ESTIMATORS_FASTSLAM2_H_
#define FULLSLAM_ESTIMATORS_FASTSLAM2_H_

#include <cstdint>
#include <memory>
#include <random>
#include <vector>

#include <Eigen/Core>

#include "fullslam/estimators/online_estimator.h"
#include "fullslam/estimators/slam_model.h"

namespace fullslam {

class FastSlam2 final : public OnlineEstimator {
 public:
  struct Options {
    int particles = 100;
    std::uint64_t seed = 1;
    double resample_threshold = 0.5;         // Resample when ESS < this · particles.
    std::shared_ptr<const SlamModel> model;  // Null: RangeBearingModel().
  };

  // Every particle starts at `start`; its pose Gaussian is start_covariance.
  FastSlam2(const Pose2& start, const Eigen::Matrix3d& start_covariance, Options options);

  const char* name() const override { return "fastslam2"; }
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
  // O(n) once (the index → tree slot table); the trees keep the slot.
  void RemoveLandmark(int index) override;

  Pose2 pose() const override;
  Eigen::Matrix3d pose_covariance() const override;
  int num_landmarks() const override { return static_cast<int>(slot_of_.size()); }
  Eigen::Vector2d landmark(int i) const override;
  Eigen::Matrix2d landmark_covariance(int i) const override;
  Eigen::MatrixXd JointLandmarkCovariance(const std::vector<int>& landmarks) const override;
  bool IsFinite() const override;

  int num_particles() const { return static_cast<int>(particles_.size()); }
  double effective_sample_size() const;
  long resamplings() const { return resamplings_; }
  // Distinct tree nodes over all particles' maps (sharing: ≪ M·n).
  long CountMapNodes() const;

  struct LandmarkEstimate {
    Eigen::Vector2d mean = Eigen::Vector2d::Zero();
    Eigen::Matrix2d covariance = Eigen::Matrix2d::Zero();
  };
  // A persistent binary tree node; leaves hold landmarks.
  struct Node {
    std::shared_ptr<const Node> child[2];
    LandmarkEstimate value;
  };

 private:
  struct Particle {
    Eigen::Vector3d pose = Eigen::Vector3d::Zero();
    Eigen::Matrix3d pose_covariance = Eigen::Matrix3d::Zero();  // Since its last draw.
    double weight = 1.0;                                        // Normalised.
    std::shared_ptr<const Node> map;
  };

  const LandmarkEstimate& Get(const Particle& p, int landmark) const;
  void Set(Particle* p, int landmark, const LandmarkEstimate& value);
  void DrawPose(Particle* p);
  void NormaliseAndResample(const std::vector<double>& log_likelihood);
  // The mixture's mean of the robot: a reference plus weighted differences.
  Eigen::Vector3d MeanPose() const;

  Options options_;
  std::vector<Particle> particles_;
  std::vector<int> slot_of_;  // Landmark index → tree slot.
  int next_slot_ = 0;
  int depth_ = 0;  // The trees hold 2^depth_ slots.
  std::mt19937_64 rng_;
  long resamplings_ = 0;
};

}  // namespace fullslam

#endif  // FULLSLAM_ESTIMATORS_FASTSLAM2_H_
