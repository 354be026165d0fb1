// fullslam/io/sensor_log.h
//
// The project's sensor-log format: plain text, one record per line, in time
// order, with a version header. It carries what the front end consumes —
// odometry (pose increments or velocity commands, with their noise) and
// scans of range–bearing observations (with the sensor noise) — and, where
// known, the truth: landmark positions, robot poses and the true landmark
// behind each observation (used only for evaluation and the
// known-correspondence mode, never by the association itself).
//
//   FULLSLAM_LOG 1                      first line, the format version
//   NAME text…                          optional, free text
//   START t x y θ                       optional initial pose (else the origin)
//   LANDMARK id x y                     a true landmark position [m]
//   TRUTH t x y θ                       the true pose at time t [s]
//   POSITION t x y                      a reference position without heading
//                                       (e.g. GPS), in its own frame
//   ODOM t dx dy dθ Σ(6)                motion since the previous motion record,
//                                       in the robot frame where it started;
//                                       Σ its covariance, upper triangle
//   VEL t v ω dt var_v var_ω            unicycle command v [m/s], ω [rad/s]
//                                       applied over (t − dt, t]
//   SCAN t n var_r var_φ                a scan at t with n observations, then
//   OBS r φ id [descriptor]             n lines: range [m], bearing [rad] (0 ahead,
//                                       counter-clockwise), the true landmark
//                                       id (−1 a false detection, '-' unknown)
//                                       and an optional descriptor (e.g. a tree
//                                       diameter [m])
//   OBS r φ id descriptor|- crr crφ cφφ  the same with the observation's own
//                                       2×2 (range, bearing) covariance, which
//                                       then replaces the scan's variances (a
//                                       landmark extractor writes these)
//   LASER t n a₀ δa max var_r r₁ … rₙ    a raw range scan: n beams at bearings
//                                       a₀ + k·δa [rad], readings [m] with
//                                       variance var_r; '-' marks a beam with no
//                                       return (max range, max [m])
//   # …                                 comment
//
// Times never go backwards. Reader errors name the file, the line and what
// was expected; a failed read returns no log.
//
// Thread-safety: plain data and stateless functions; safe to call
// concurrently on different streams, and on different paths for
// WriteSensorLogFile (its temporary file is per process: atomic_file.h).
#ifndef FULLSLAM_IO_SENSOR_LOG_H_
#define FULLSLAM_IO_SENSOR_LOG_H_

#include <iosfwd>
#include <limits>
#include <map>
#include <optional>
#include <string>
#include <variant>
#include <vector>

#include <Eigen/Core>

#include "fullslam/common/status.h"
#include "fullslam/geometry/pose2.h"

namespace fullslam {

constexpr int kSensorLogVersion = 1;
// Observation ids that are not landmarks.
constexpr int kFalseDetection = -1;
constexpr int kUnknownId = -2;

struct OdometryRecord {
  double time_s = 0.0;
  Pose2 increment;  // In the robot frame at the start of the motion.
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
};

struct VelocityRecord {
  double time_s = 0.0;
  double v = 0.0;      // [m/s]
  double omega = 0.0;  // [rad/s]
  double dt_s = 0.0;   // Applied over (time_s − dt_s, time_s].
  double var_v = 0.0;
  double var_omega = 0.0;
};

struct Observation {
  double range = 0.0;
  double bearing_rad = 0.0;
  int true_id = kUnknownId;
  std::optional<double> descriptor;
  // The observation's own (range, bearing) covariance; without it the scan's
  // diag(var_range, var_bearing).
  std::optional<Eigen::Matrix2d> covariance;
};

struct ScanRecord {
  double time_s = 0.0;
  double var_range = 0.0;
  double var_bearing = 0.0;
  std::vector<Observation> observations;

  // The (range, bearing) covariance of observation i.
  Eigen::Matrix2d Covariance(std::size_t i) const;
};

// A raw range scan (a laser's), before landmark extraction.
struct LaserScanRecord {
  double time_s = 0.0;
  double angle_min_rad = 0.0;        // Bearing of beam 0 (0 ahead, counter-clockwise).
  double angle_increment_rad = 0.0;  // Between consecutive beams (> 0).
  double max_range = 0.0;            // [m]
  double var_range = 0.0;            // Range noise variance [m²].
  // One reading per beam [m]; +∞ where the beam had no return.
  std::vector<double> ranges;

  double Bearing(std::size_t beam) const {
    return angle_min_rad + static_cast<double>(beam) * angle_increment_rad;
  }
  static bool IsReturn(double range) { return range < std::numeric_limits<double>::infinity(); }
};

struct TruthRecord {
  double time_s = 0.0;
  Pose2 pose;
};

struct PositionRecord {
  double time_s = 0.0;
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
};

using LogRecord = std::variant<OdometryRecord,
                               VelocityRecord,
                               ScanRecord,
                               TruthRecord,
                               PositionRecord,
                               LaserScanRecord>;
double RecordTime(const LogRecord& record);

struct SensorLog {
  std::string name;
  std::optional<Pose2> start;
  std::optional<double> start_time_s;
  std::map<int, Eigen::Vector2d> landmarks;  // Truth, where known.
  std::vector<LogRecord> records;            // In time order.

  std::size_t NumScans() const;       // SCAN records.
  std::size_t NumLaserScans() const;  // LASER records.
  std::size_t NumObservations() const;
  std::size_t NumMotions() const;  // ODOM + VEL records.
};

// The rules every record obeys, one set for the reader and the writer:
// finite numbers, positive SCAN/LASER variances, non-negative VEL variances
// and dt, no negative ODOM variance, positive definite OBS covariances,
// readings within [0, max_range] (or +inf, no return), valid ids. Errors
// name the record and the field (InvalidArgument); the reader adds
// file:line.
Status ValidateStart(double time_s, const Pose2& pose);
Status ValidateLandmark(int id, const Eigen::Vector2d& position);
Status ValidateObservation(const Observation& observation);
Status ValidateRecord(const OdometryRecord& record);
Status ValidateRecord(const VelocityRecord& record);
Status ValidateRecord(const ScanRecord& record);
Status ValidateRecord(const TruthRecord& record);
Status ValidateRecord(const PositionRecord& record);
Status ValidateRecord(const LaserScanRecord& record);
Status ValidateRecord(const LogRecord& record);
// Every record, the landmarks, START, a name without line breaks, and time
// order: what WriteSensorLog checks before it writes anything.
Status ValidateSensorLog(const SensorLog& log);

// A UTF-8 byte-order mark before the header is skipped.
Result<SensorLog> ReadSensorLog(std::istream& in, const std::string& name);
Result<SensorLog> ReadSensorLogFile(const std::string& path);
Status WriteSensorLog(const SensorLog& log, std::ostream& out);
// Both writers refuse (InvalidArgument, nothing written) a log that
// ValidateSensorLog refuses. WriteSensorLogFile is atomic (AtomicFile).
Status WriteSensorLogFile(const SensorLog& log, const std::string& path);

}  // namespace fullslam

#endif  // FULLSLAM_IO_SENSOR_LOG_H_
