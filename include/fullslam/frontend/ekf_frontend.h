// fullslam/frontend/ekf_frontend.h
//
// The incremental EKF-SLAM front end: it consumes a sensor log record by
// record — prediction on ODOM/VEL, and on each SCAN association, correction
// and map insertion — and keeps every decision it makes, so that the online
// pipeline can turn them into graph factors.
//
// Landmark management: with known correspondences (the log's true ids) a
// landmark enters the map on its first sighting, confirmed, and false
// detections (id −1) are ignored. Otherwise a landmark enters as tentative
// on a "new" observation, is confirmed after `confirm_sightings` sightings
// (its first included) within `confirm_window_scans` scans, and is removed
// from the state if it is not. Ambiguous observations are dropped.
//
// Checks: every number the filter takes from a record (ODOM, VEL, SCAN/OBS)
// goes through CheckFinite and CheckNoiseCovariance first — finite values, noise
// covariances symmetric and PSD (motion) or positive definite (measurement)
// — and after each prediction, correction and insertion the filter must be
// finite, and every correction's innovation covariance positive definite
// (a negative NIS means the state covariance lost its definiteness); Process returns an error
// naming the step or scan and the cause otherwise, and the front end must not be used after such an
// error. One scan cannot allocate beyond its share: the association's joint tests are limited
// (association.h) and at most `max_new_landmarks_per_scan` landmarks enter the state per scan (the
// state's covariance is dense, O(n²)); what a limit dropped is noted in ScanResult::note.
//
// The filter is any online estimator (estimators/estimator_factory.h:
// Options::estimator.kind, the EKF by default); the front end is the same
// for all of them, except that an estimator which associates itself
// (FastSLAM 2.0 with per-particle association) gets each scan's candidates
// — the landmarks inside the new-landmark gate of its moments — in place of
// NN/JCBB, and the front end records the decisions it returns: new landmarks
// tentative until confirmed as above, and the landmarks the estimator lost
// removed (ScanResult::removed_ids). Sightings are those of the estimator's
// representative hypothesis (FastSLAM: the most likely particle at each
// scan), so a landmark only the others started and the representative does
// not confirm within the window is removed from every hypothesis.
// Thread-safety: none; one EkfFrontEnd per thread. The const accessors are
// safe concurrently while no thread calls Process or Run.
#ifndef FULLSLAM_FRONTEND_EKF_FRONTEND_H_
#define FULLSLAM_FRONTEND_EKF_FRONTEND_H_

#include <initializer_list>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "fullslam/common/status.h"
#include "fullslam/ekf/ekf_slam.h"
#include "fullslam/estimators/estimator_factory.h"
#include "fullslam/frontend/association.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam {

class EkfFrontEnd {
 public:
  struct Options {
    AssociationMethod association = AssociationMethod::kJcbb;
    AssociationOptions gates;
    // Which filter and its options (estimator.ekf: the EKF's).
    EstimatorOptions estimator;
    int confirm_sightings = 3;
    int confirm_window_scans = 10;
    // Correct each scan with one joint update (true) or one observation at a
    // time (false).
    bool batch_update = true;
    // Most landmarks one scan may add; the scan's further "new" observations
    // are dropped (Decision::capped). Each adds two rows and columns to the
    // dense covariance, so 5000 of them would take gigabytes; far above a
    // normal scan (the data/ logs: ≤ 28 observations).
    int max_new_landmarks_per_scan = 100;
    // Start pose covariance (the start is usually known).
    Eigen::Matrix3d start_covariance = 1e-10 * Eigen::Matrix3d::Identity();
  };

  // What the front end decided for one observation.
  struct Decision {
    int landmark_id = -1;    // Stable id of the landmark it went to, or −1.
    bool created = false;    // It created that landmark.
    bool ambiguous = false;  // Dropped: between the gates.
    bool ignored = false;    // Dropped: a known false detection.
    bool capped = false;     // Dropped: past a per-scan limit (ScanResult::note).
    int true_id = kUnknownId;
    // For evaluation only (never used to decide): a landmark created from an
    // observation of the same true landmark was in the map at decision time.
    bool truth_in_map = false;
  };

  struct ScanResult {
    double time_s = 0.0;
    std::vector<Decision> decisions;  // Per observation, in the scan's order.
    std::vector<double> nis;          // Per correction: νᵀ S⁻¹ ν (2 dof).
    // Landmarks dropped after this scan: tentative ones past their window,
    // and (an estimator that associates itself) those it lost.
    std::vector<int> removed_ids;
    // (stable id, true id of the observation that started it) of every
    // landmark this scan added — with an estimator that associates itself,
    // also those only its other hypotheses started.
    std::vector<std::pair<int, int>> started;
    std::string note;  // What a per-scan limit dropped; empty if none.
  };

  struct PoseEstimate {
    double time_s = 0.0;
    Pose2 pose;
    Eigen::Matrix3d covariance;
  };

  struct Landmark {
    int id = -1;               // Stable id (the true id in known mode).
    int true_id = kUnknownId;  // The true id of the observation that created it.
    bool confirmed = false;
    int sightings = 0;
    int created_scan = 0;
  };

  EkfFrontEnd(const SensorLog& log, Options options);

  // Processes one record (in log order). An error names the motion step or
  // scan and its time: a value that is not finite, a noise covariance that is
  // not PSD (motion) or positive definite (measurement), or a state that is
  // not finite after the step; the filter is then not to be used further.
  Status Process(const LogRecord& record);
  // Processes the whole log.
  Status Run(const SensorLog& log);

  // The filter (named for the default, the EKF).
  const OnlineEstimator& ekf() const { return *ekf_; }
  const OnlineEstimator& estimator() const { return *ekf_; }
  const std::vector<Landmark>& landmarks() const { return landmarks_; }  // By state index.
  const std::vector<PoseEstimate>& trajectory() const { return trajectory_; }
  const std::vector<ScanResult>& scans() const { return scans_; }
  int num_confirmed() const;
  long jcbb_budget_exhaustions() const { return jcbb_exhaustions_; }
  // Pairings dropped by the association's support test (association.h).
  long unsupported_pairings() const { return unsupported_; }
  // Observations made new by mutual exclusion (AssociationOptions).
  long new_by_exclusion() const { return new_by_exclusion_; }
  // The scans' notes (ScanResult::note), each prefixed with the scan and time.
  const std::vector<std::string>& notes() const { return notes_; }

 private:
  // One scan's observations as measurements z = (range, bearing), each with
  // its noise R.
  struct Measurements {
    std::vector<Eigen::Vector2d> z;
    std::vector<Eigen::Matrix2d> R;
  };

  Status ProcessScan(const ScanRecord& scan);
  // 0 … n−1: every landmark in the state, the association's candidates.
  std::vector<int> AllLandmarkIndices() const;
  // Counts a sighting of the landmark at `index`, confirming it when it has
  // enough; returns it.
  Landmark& RecordSighting(int index);
  // The steps of ProcessScan, in order.
  Status CheckScan(const ScanRecord& scan) const;
  Measurements ReadObservations(const ScanRecord& scan, ScanResult* result) const;
  Status DecideKnown(const ScanRecord& scan, std::vector<int>* decision, ScanResult* result) const;
  std::vector<int> DecideByAssociation(const Measurements& m, ScanResult* result);
  void CorrectAssociated(const std::vector<int>& decision,
                         const Measurements& m,
                         ScanResult* result);
  void InsertNewLandmarks(const ScanRecord& scan,
                          int scan_index,
                          const std::vector<int>& decision,
                          const Measurements& m,
                          ScanResult* result);
  void CorrectInEstimator(const ScanRecord& scan,
                          int scan_index,
                          const Measurements& m,
                          ScanResult* result);
  void DropExpiredTentative(int scan_index, ScanResult* result);
  void RecordPose(double time_s);
  Status ProcessMotion(const LogRecord& record);
  // "step k (ODOM at t = … s)" / "scan k (t = … s)" for messages.
  std::string MotionWhere(const char* tag, double time_s) const;
  std::string ScanWhere(double time_s) const;

  Options options_;
  std::unique_ptr<OnlineEstimator> ekf_;
  std::vector<Landmark> landmarks_;
  std::map<int, int> index_of_true_id_;  // Known mode.
  int next_id_ = 0;
  std::vector<PoseEstimate> trajectory_;
  std::vector<ScanResult> scans_;
  long jcbb_exhaustions_ = 0;
  long unsupported_ = 0;
  long new_by_exclusion_ = 0;
  int motion_steps_ = 0;
  std::vector<std::string> notes_;
};

// The one check of a noise covariance taken from a log line (ODOM's Σ, VEL's
// diag(σ²v, σ²ω), an observation's R): OK when every entry is finite, Σ is
// symmetric and, with `definite`, positive definite, else positive
// semi-definite — Σ + 1e-12·I positive definite, the floor OnlineSlam puts
// under a motion's covariance before inverting it, so what passes here has
// a valid graph information. `what` names the matrix in the message.
Status CheckNoiseCovariance(const Eigen::Ref<const Eigen::MatrixXd>& covariance,
                            bool definite,
                            const std::string& what);
// OK when every one of `values` is finite; `what` names them in the message.
Status CheckFinite(std::initializer_list<double> values, const std::string& what);

}  // namespace fullslam

#endif  // FULLSLAM_FRONTEND_EKF_FRONTEND_H_
