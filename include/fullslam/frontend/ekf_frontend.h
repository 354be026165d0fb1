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
// Thread-safety: none; one EkfFrontEnd per thread. The const accessors are
// safe concurrently while no thread calls Process or Run.
#ifndef FULLSLAM_FRONTEND_EKF_FRONTEND_H_
#define FULLSLAM_FRONTEND_EKF_FRONTEND_H_

#include <map>
#include <vector>

#include "fullslam/common/status.h"
#include "fullslam/ekf/ekf_slam.h"
#include "fullslam/frontend/association.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam {

class EkfFrontEnd {
 public:
  struct Options {
    AssociationMethod association = AssociationMethod::kJcbb;
    AssociationOptions gates;
    EkfSlam::Options ekf;
    int confirm_sightings = 3;
    int confirm_window_scans = 10;
    // Correct each scan with one joint update (true) or one observation at a
    // time (false).
    bool batch_update = true;
    // Start pose covariance (the start is usually known).
    Eigen::Matrix3d start_covariance = 1e-10 * Eigen::Matrix3d::Identity();
  };

  // What the front end decided for one observation.
  struct Decision {
    int landmark_id = -1;    // Stable id of the landmark it went to, or −1.
    bool created = false;    // It created that landmark.
    bool ambiguous = false;  // Dropped: between the gates.
    bool ignored = false;    // Dropped: a known false detection.
    int true_id = kUnknownId;
    // For evaluation only (never used to decide): a landmark created from an
    // observation of the same true landmark was in the map at decision time.
    bool truth_in_map = false;
  };

  struct ScanResult {
    double time_s = 0.0;
    std::vector<Decision> decisions;  // Per observation, in the scan's order.
    std::vector<double> nis;          // Per correction: νᵀ S⁻¹ ν (2 dof).
    std::vector<int> removed_ids;     // Tentative landmarks dropped after this scan.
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

  // Processes one record (in log order).
  Status Process(const LogRecord& record);
  // Processes the whole log.
  Status Run(const SensorLog& log);

  const EkfSlam& ekf() const { return ekf_; }
  const std::vector<Landmark>& landmarks() const { return landmarks_; }  // By state index.
  const std::vector<PoseEstimate>& trajectory() const { return trajectory_; }
  const std::vector<ScanResult>& scans() const { return scans_; }
  int num_confirmed() const;
  long jcbb_budget_exhaustions() const { return jcbb_exhaustions_; }
  // Pairings dropped by the association's support test (association.h).
  long unsupported_pairings() const { return unsupported_; }

 private:
  // One scan's observations as measurements z = (range, bearing), each with
  // its noise R.
  struct Measurements {
    std::vector<Eigen::Vector2d> z;
    std::vector<Eigen::Matrix2d> R;
  };

  Status ProcessScan(const ScanRecord& scan);
  // The steps of ProcessScan, in order.
  Measurements ReadObservations(const ScanRecord& scan, ScanResult* result) const;
  Status DecideKnown(const ScanRecord& scan, std::vector<int>* decision, ScanResult* result) const;
  std::vector<int> DecideByAssociation(const Measurements& m);
  void CorrectAssociated(const std::vector<int>& decision,
                         const Measurements& m,
                         ScanResult* result);
  void InsertNewLandmarks(const ScanRecord& scan,
                          int scan_index,
                          const std::vector<int>& decision,
                          const Measurements& m,
                          ScanResult* result);
  void DropExpiredTentative(int scan_index, ScanResult* result);
  void RecordPose(double time_s);

  Options options_;
  EkfSlam ekf_;
  std::vector<Landmark> landmarks_;
  std::map<int, int> index_of_true_id_;  // Known mode.
  int next_id_ = 0;
  std::vector<PoseEstimate> trajectory_;
  std::vector<ScanResult> scans_;
  long jcbb_exhaustions_ = 0;
  long unsupported_ = 0;
};

}  // namespace fullslam

#endif  // FULLSLAM_FRONTEND_EKF_FRONTEND_H_
