// fullslam/estimators/online_estimator.h
//
// What every online SLAM filter offers the front end (frontend/ekf_frontend.h),
// the association (frontend/association.h) and the evaluation: prediction,
// innovations for the gates and JCBB, corrections, map insertion and
// removal, and the marginals of the robot and of any set of landmarks.
// Landmarks are indexed 0 … n−1 in insertion order; RemoveLandmark shifts
// the later ones down by one. The implementations: EkfSlam (ekf/ekf_slam.h),
// UkfSlam, EifSlam, SeifSlam and FastSlam2 (this folder); MakeEstimator
// (estimator_factory.h) builds one by name.
//
// Contract shared by the implementations: the robot state is (x, y, θ), a
// landmark (x, y); z is a 2-vector with noise covariance R (positive
// definite) and Q a motion increment's covariance (positive semi-definite);
// every index passed must be valid (the front end's checks guarantee it).
// What a call costs differs per estimator and is stated in its header.
// Thread-safety: none; one estimator per thread. Const methods may be called
// concurrently while no thread modifies the estimator.
#ifndef FULLSLAM_ESTIMATORS_ONLINE_ESTIMATOR_H_
#define FULLSLAM_ESTIMATORS_ONLINE_ESTIMATOR_H_

#include <vector>

#include <Eigen/Core>

#include "fullslam/geometry/pose2.h"

namespace fullslam {

class OnlineEstimator {
 public:
  // The innovation of one observation against one landmark.
  struct Innovation {
    Eigen::Vector2d nu = Eigen::Vector2d::Zero();  // z − h(x̂), bearing wrapped.
    Eigen::Matrix2d S = Eigen::Matrix2d::Zero();   // Its covariance (H P Hᵀ + R).
    double mahalanobis2 = 0.0;                     // νᵀ S⁻¹ ν.
  };

  virtual ~OnlineEstimator() = default;
  // "ekf", "ukf", "eif", "seif", "fastslam2".
  virtual const char* name() const = 0;

  // x_R ← x_R ⊕ u, u an increment in the robot frame with covariance Q.
  virtual void PredictOdometry(const Pose2& increment, const Eigen::Matrix3d& Q) = 0;
  // Unicycle command (v, ω) for dt with variances on v and ω: its increment
  // and first-order covariance, then PredictOdometry.
  void PredictVelocity(double v, double omega, double dt, double var_v, double var_omega);
  // Marks the start of a scan (its corrections follow).
  virtual void BeginScan() = 0;

  virtual Innovation ComputeInnovation(int landmark,
                                       const Eigen::Vector2d& z,
                                       const Eigen::Matrix2d& R) const = 0;
  // The gate's question: every observation z[i] (noise R[i]) against one
  // landmark; (*out)[i] is exactly ComputeInnovation(landmark, z[i], R[i]).
  // By default one call each; an estimator whose per-landmark work is
  // costly (SeifSlam's local covariance recovery) does that work once.
  virtual void ComputeInnovations(int landmark,
                                  const std::vector<Eigen::Vector2d>& z,
                                  const std::vector<Eigen::Matrix2d>& R,
                                  std::vector<Innovation>* out) const;
  // Joint innovation of several (landmark, z, R) triples: ν stacked, S (2m×2m).
  virtual void ComputeJointInnovation(const std::vector<int>& landmarks,
                                      const std::vector<Eigen::Vector2d>& z,
                                      const std::vector<Eigen::Matrix2d>& R,
                                      Eigen::VectorXd* nu,
                                      Eigen::MatrixXd* S) const = 0;

  // One correction; returns its innovation (before the correction).
  virtual Innovation Update(int landmark, const Eigen::Vector2d& z, const Eigen::Matrix2d& R);
  // All pairs of one scan at once; R[a] is the covariance of z[a].
  virtual void UpdateBatch(const std::vector<int>& landmarks,
                           const std::vector<Eigen::Vector2d>& z,
                           const std::vector<Eigen::Matrix2d>& R) = 0;
  // Appends a landmark from observation z; returns its index.
  virtual int AddLandmark(const Eigen::Vector2d& z, const Eigen::Matrix2d& R) = 0;

  // Estimators that decide a scan's data association themselves (FastSlam2
  // with per-particle association: each particle its own). The front end
  // then gates on the estimator's moments, hands over every observation's
  // candidates, and takes the decisions back instead of running NN/JCBB,
  // UpdateBatch and AddLandmark.
  virtual bool AssociatesItself() const { return false; }
  struct OwnAssociation {
    // Per observation, the decision of the estimator's representative
    // hypothesis (FastSlam2: the most likely particle): a landmark index
    // (those ≥ num_landmarks() before the call are new), or −1 when the
    // observation was dropped by `max_new` (Decision::capped).
    std::vector<int> landmark;
    std::vector<bool> created;
    // New landmark indices in order, each with the observation that created it.
    std::vector<int> new_landmarks;
    std::vector<int> created_by;
    // The representative's νᵀ S⁻¹ ν of each associated observation.
    std::vector<double> nis;
    // Landmarks no hypothesis holds any more (FastSlam2: lost at
    // resampling), ascending: their moments are NaN and the caller removes
    // them (RemoveLandmark, from the back).
    std::vector<int> orphaned;
  };
  // Corrects with one scan: candidates[i] are the landmarks observation i
  // may go to; at most `max_new` landmarks are created. Only called when
  // AssociatesItself(); the default is an empty decision set.
  virtual OwnAssociation CorrectAssociating(const std::vector<Eigen::Vector2d>& z,
                                            const std::vector<Eigen::Matrix2d>& R,
                                            const std::vector<std::vector<int>>& candidates,
                                            int max_new);
  virtual void RemoveLandmark(int index) = 0;

  virtual Pose2 pose() const = 0;
  virtual Eigen::Matrix3d pose_covariance() const = 0;
  virtual int num_landmarks() const = 0;
  virtual Eigen::Vector2d landmark(int i) const = 0;
  virtual Eigen::Matrix2d landmark_covariance(int i) const = 0;
  // The joint covariance of the listed landmarks (2k × 2k, in that order):
  // the joint landmark NEES (slam/consistency.h) needs their correlations.
  virtual Eigen::MatrixXd JointLandmarkCovariance(const std::vector<int>& landmarks) const = 0;
  // True when the estimate is finite (each estimator says how far it looks).
  virtual bool IsFinite() const = 0;
};

}  // namespace fullslam

#endif  // FULLSLAM_ESTIMATORS_ONLINE_ESTIMATOR_H_
