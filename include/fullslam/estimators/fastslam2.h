// fullslam/estimators/fastslam2.h
//
// FastSLAM 2.0 (Montemerlo, Thrun, Koller & Wegbreit, IJCAI 2003): a
// Rao-Blackwellised particle filter — M particles, each a robot pose and a
// map of independent landmark EKFs given that particle's path.
//  - prediction: each particle's pose is kept as a Gaussian N(x_p, Σ_p)
//    propagated through the motion model (O(M)); it is sampled when the
//    scan's observations arrive, so several motion steps between scans are
//    one proposal;
//  - correction, with the caller's data association: the proposal is
//    N(x_p, Σ_p) refined by the scan's observations one after another
//    against the particle's landmarks (Kalman form, so Σ_p = 0 is fine); the
//    pose is drawn from it, each observed landmark's EKF is updated at the
//    drawn pose, and the weight multiplies by the observations' likelihood
//    N(ν; 0, H_R Σ_p H_Rᵀ + H_L Σ_l H_Lᵀ + R) (chained);
//  - or, with `per_particle_association` (the paper's unknown data
//    association), each particle decides each observation itself
//    (CorrectAssociating): its maximum-likelihood landmark among the
//    caller's candidates that it holds, not yet used in this scan, and
//    inside its own gate χ²₂(new_landmark_probability) under the proposal's
//    S — or a new landmark, whose likelihood is that of an unmapped one,
//    r·ρ (range r, `unmapped_density` ρ per m²). The particles that start a
//    landmark for the same observation share its index; the others do not
//    hold it, and the mixture moments of a landmark are taken over the
//    particles that hold it. The decisions reported are the most likely
//    particle's;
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
    bool per_particle_association = false;
    double new_landmark_probability = 0.9999;  // A particle's own gate.
    double unmapped_density = 0.1;             // [1/m²]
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
  bool AssociatesItself() const override { return options_.per_particle_association; }
  // O(M·Σ|candidates|·log n) for the decisions, then as UpdateBatch.
  OwnAssociation CorrectAssociating(const std::vector<Eigen::Vector2d>& z,
                                    const std::vector<Eigen::Matrix2d>& R,
                                    const std::vector<std::vector<int>>& candidates,
                                    int max_new) override;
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
  // Null when p's map does not hold the landmark (per-particle association).
  const LandmarkEstimate* Find(const Particle& p, int landmark) const;
  void Set(Particle* p, int landmark, const LandmarkEstimate& value);
  // A new landmark index (its tree slot), held by no particle yet.
  int AllocateLandmark();
  // Each particle's weight in the mixture over those holding every listed
  // landmark, renormalised (0 for the others); empty when none holds them all.
  std::vector<double> HolderWeights(const std::vector<int>& landmarks) const;
  // The proposal's step for one observation of l: refines p's pose Gaussian
  // and returns log N(ν; 0, S), S's Mahalanobis distance into *d2.
  double RefineProposal(Particle* p,
                        const LandmarkEstimate& l,
                        const Eigen::Vector2d& z,
                        const Eigen::Matrix2d& R,
                        double* d2 = nullptr) const;
  // l's EKF corrected by z at p's (drawn) pose; and a landmark started from z.
  LandmarkEstimate Corrected(const Particle& p,
                             LandmarkEstimate l,
                             const Eigen::Vector2d& z,
                             const Eigen::Matrix2d& R) const;
  LandmarkEstimate Started(const Particle& p,
                           const Eigen::Vector2d& z,
                           const Eigen::Matrix2d& R) const;
  // One particle's decisions for a scan (CorrectAssociating): per
  // observation a landmark, kNew or kDropped; returns the log-likelihood.
  double DecideForParticle(Particle* p,
                           const std::vector<Eigen::Vector2d>& z,
                           const std::vector<Eigen::Matrix2d>& R,
                           const std::vector<std::vector<int>>& candidates,
                           std::vector<int>* choice,
                           std::vector<double>* nis) const;
  void DrawPose(Particle* p);
  // After a resampling: the landmarks of partial_slots_ that no particle
  // holds any more (ascending), dropping the slots every particle holds.
  std::vector<int> FindOrphans();
  void NormaliseAndResample(const std::vector<double>& log_likelihood);
  // The mixture's mean of the robot: a reference plus weighted differences.
  Eigen::Vector3d MeanPose() const;

  Options options_;
  std::vector<Particle> particles_;
  std::vector<int> slot_of_;  // Landmark index → tree slot.
  int next_slot_ = 0;
  int depth_ = 0;  // The trees hold 2^depth_ slots.
  // Some landmark is held by only some particles (per-particle association);
  // the tree slots that may be (each checked after a resampling).
  bool partial_maps_ = false;
  std::vector<int> partial_slots_;
  std::mt19937_64 rng_;
  long resamplings_ = 0;
};

}  // namespace fullslam

#endif  // FULLSLAM_ESTIMATORS_FASTSLAM2_H_
