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
//   ω = v_c tan α / L, and the laser at (L + a, b) from the rear axle (the
//   drawing measures a from the front axle: 3.78 m, as in Guivant & Nebot)
//   moves by dt·(v_c − ω b, ω (L + a), ω) in its own frame — with a alone
//   (0.95 m) the laser's path is off by up to 2·2.83 m between headings and
//   JCBB maps trees several times over (1349 landmarks, 31.5 m from GPS,
//   against 378 and 3.5 m). Each input holds until the next;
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
//   Motion noise (UtiasOptions::motion_noise): by default σ_v, σ_ω are
//   white-noise densities, so a record over dt gets the variance of the
//   mean error over dt, σ²/dt, and the pose variance over any stretch grows
//   with its duration (σ²·T), however the commands are cut into records;
//   per-record gives every record σ² (the pose variance then grows with
//   Σ dt², which shrinks as the record rate rises: robot 1's rows over a
//   37 s gap without sightings give a heading σ of 0.09 rad, white 0.61).
// Freiburg EKF-SLAM simulation (range_bearing/freiburg_ekf_slam_sim):
//   ODOMETRY r1 t r2 (rotate, translate, rotate) becomes the increment
//   (t cos r1, t sin r1, r1 + r2), one step per second; SENSOR id range
//   bearing lines are that step's scan with known ids; world.dat gives the
//   landmarks.
// CARMEN logs (laser2d/*-corrected.log.gz; gzipped or plain, read with
//   zlib): ODOM x y θ tv rv accel t host t_logger becomes an ODOM increment
//   between consecutive odometry poses, with covariance diag(σ_xy², σ_xy²,
//   σ_θ²) from CarmenOptions' random-walk model (variances linear in the
//   distance moved and the angle turned); FLASER n r₁…rₙ x y θ
//   ox oy oθ t host t_logger becomes a LASER scan (n beams over `fov`
//   centred ahead: spacing fov/(n−1) for odd n — 361 over 180° —, fov/n for
//   even n — 180 at 1° —; readings ≥ max_range are no returns) and a TRUTH
//   record with the (scan-matched, "corrected") pose x y θ. The log starts at
//   the first scan, at its corrected pose; odometry before it is dropped.
//   These corrected logs restart the odometry after every scan with an ODOM
//   (stamped 0) that repeats the scan's corrected pose: that message is a new
//   origin for the increments, never motion — otherwise the odometry would
//   carry the corrections.
//   Times are the IPC timestamps, in file order (a stamp that goes backwards
//   is held at the latest one); where a log prints them too coarsely to
//   tell messages apart (CSAIL: "1.13486e+09", 10 s steps) each run of equal
//   stamps is spread evenly up to the next stamp (a run at the end, which
//   has none, at the log's mean message interval), and the report says so.
//   PARAM, SYNC, NEFF and comments are skipped (counted). An ODOM or FLASER
//   line must hold exactly the values its layout (and FLASER's beam count)
//   announces: the fields are found by position.
// Every import: a directory given as a file is an error that says so; a
// UTF-8 byte-order mark is skipped; integer id columns must hold whole
// numbers in int's range; the imported log must pass ValidateSensorLog
// (sensor_log.h), or the import fails.
//
// Thread-safety: stateless functions; safe to call concurrently.
#ifndef FULLSLAM_IO_DATASET_IMPORT_H_
#define FULLSLAM_IO_DATASET_IMPORT_H_

#include <iosfwd>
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

enum class MotionNoise {
  kWhite,      // σ is a white-noise density: a record over dt has variance σ²/dt.
  kPerRecord,  // Every record has variance σ², whatever its dt.
};
const char* ToString(MotionNoise model);

struct UtiasOptions {
  int robot = 1;             // 1..5
  double sigma_v = 0.05;     // [m/s] (white: over one second, m/s·√s)
  double sigma_omega = 0.1;  // [rad/s] (white: rad/s·√s)
  MotionNoise motion_noise = MotionNoise::kWhite;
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

struct CarmenOptions {
  double max_range = 80.0;              // Readings at or beyond are no returns [m].
  double fov = 3.14159265358979323846;  // Of a FLASER scan [rad].
  double sigma_range = 0.03;            // Laser range noise [m].
  // Odometry noise as a random walk: each ODOM increment's variance grows
  // linearly with the distance d it moved and the angle |Δθ| it turned,
  //   σ_x² = σ_y² = xy_per_sqrt_m²·d + xy_per_sqrt_rad²·|Δθ| + floor²,
  //   σ_θ² = theta_per_sqrt_m²·d + theta_per_sqrt_rad²·|Δθ| + floor²,
  // so that the variance composed over a stretch does not depend on how
  // often the robot logged its odometry (a per-record σ linear in d would
  // shrink with the logging rate). Fitted to Intel's odometry against its
  // corrected poses, scan to scan (902 intervals of 0.55 m and 0.67 rad on
  // average, the 2% largest errors left out): variances per metre 0.0023 m²
  // and 0.0050 rad², per radian 0.00032 m² and 0.00029 rad². CSAIL's fit is
  // 2–3 times larger per metre and 10 times per radian turned.
  double xy_per_sqrt_m = 0.05;       // [m/√m]
  double xy_per_sqrt_rad = 0.02;     // [m/√rad]
  double theta_per_sqrt_m = 0.07;    // [rad/√m]
  double theta_per_sqrt_rad = 0.02;  // [rad/√rad]
  double xy_floor = 0.001;           // Per record [m].
  double theta_floor = 0.001;        // Per record [rad].
};
Result<SensorLog> ImportCarmen(const std::string& path,
                               const CarmenOptions& options,
                               ImportReport* report);
// The same from a plain-text stream; `name` stands for the file in errors.
Result<SensorLog> ImportCarmen(std::istream& in,
                               const std::string& name,
                               const CarmenOptions& options,
                               ImportReport* report);

}  // namespace fullslam

#endif  // FULLSLAM_IO_DATASET_IMPORT_H_
