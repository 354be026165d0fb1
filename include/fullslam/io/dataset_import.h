// fullslam/io/dataset_import.h
//
// Imports of the public range–bearing datasets (../shared/datasets,
// PROVENANCE.md) into the sensor-log format. What each assumes:
//
// Victoria Park (landmark2d/victoria_park/rfs-slam_processed): inputs.dat
//   (time [s], encoder speed v_e [m/s], steering α [rad]), measurements.dat
//   (time [s], range [m], bearing [rad] across the 0..π scan with 0 = the
//   scanner's right, tree diameter [m]), gps.dat (time [s], x, y [m]). The
//   robot pose is the laser's: with the Ackermann model of the ACFR
//   documentation (info.txt: a, b, H, L), v_c = v_e / (1 − tan α · H/L),
//   ω = v_c tan α / L, and the laser at (a, b) in the vehicle frame moves by
//   dt·(v_c − ω b, ω a, ω) in its own frame. Each input holds until the next;
//   an interval is split at every scan time so that a scan sees the pose at
//   its own time. Bearings become forward-x (φ − π/2). Odometry covariance
//   carries σ_v, σ_α through the model's Jacobian. GPS becomes POSITION
//   records (its own frame, shifted and rotated by RFS-SLAM's authors).
//   True ids are unknown.
// UTIAS MRCLAM (range_bearing/mrclam/MRCLAM_DatasetN): RobotK_Odometry.dat
//   (time [s, UNIX], v [m/s], ω [rad/s]) as VEL records — each command holds
//   until the next row, split at scan times; RobotK_Measurement.dat (time,
//   barcode, range [m], bearing [rad]) grouped into scans by time, barcodes
//   mapped to subjects through Barcodes.dat; subjects 6–20 are landmarks (ids
//   = subject numbers, positions from Landmark_Groundtruth.dat), subjects 1–5
//   are the other robots and are dropped (counted), as are unknown barcodes.
//   The robot starts at the origin (its ground truth is not in the copy).
// Freiburg EKF-SLAM simulation (range_bearing/freiburg_ekf_slam_sim):
//   ODOMETRY r1 t r2 (rotate, translate, rotate) becomes the increment
//   (t cos r1, t sin r1, r1 + r2), one step per second; SENSOR id range
//   bearing lines are that step's scan with known ids; world.dat gives the
//   landmarks.
#ifndef FULLSLAM_IO_DATASET_IMPORT_H_
#define FULLSLAM_IO_DATASET_IMPORT_H_

#include <string>
#include <vector>

#include "fullslam/common/status.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam {

struct ImportReport {
  std::vector<std::string> notes;  // What was dropped or assumed, with counts.
};

struct VictoriaParkOptions {
  double a = 0.95, b = 0.5, H = 0.76, L = 2.83;  // Vehicle geometry [m] (info.txt).
  double sigma_speed = 0.5;                      // Encoder speed noise [m/s].
  double sigma_steering = 0.05;                  // Steering noise [rad].
  double sigma_range = 0.5;                      // [m]
  double sigma_bearing = 0.03;                   // [rad]
};
Result<SensorLog> ImportVictoriaPark(const std::string& dir,
                                     const VictoriaParkOptions& options,
                                     ImportReport* report);

struct UtiasOptions {
  int robot = 1;                // 1..5
  double sigma_v = 0.05;        // [m/s]
  double sigma_omega = 0.1;     // [rad/s]
  double sigma_range = 0.15;    // [m]
  double sigma_bearing = 0.05;  // [rad]
};
Result<SensorLog> ImportUtias(const std::string& dir,
                              const UtiasOptions& options,
                              ImportReport* report);

struct FreiburgOptions {
  double sigma_xy = 0.05;      // Odometry noise per step [m].
  double sigma_theta = 0.01;   // [rad]
  double sigma_range = 0.1;    // [m]
  double sigma_bearing = 0.1;  // [rad]
};
Result<SensorLog> ImportFreiburg(const std::string& dir,
                                 const FreiburgOptions& options,
                                 ImportReport* report);

}  // namespace fullslam

#endif  // FULLSLAM_IO_DATASET_IMPORT_H_
