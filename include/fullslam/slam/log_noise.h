// fullslam/slam/log_noise.h
//
// A sensor log's stated noise (sensor_log.h), described and rescaled: the
// step from a noise calibration (backend/noise_calibration.h, made on the
// graph of a run) back to a log that the EKF and the graph both re-run on.
// What ScaleLogNoise promises, with s the σ ratio of each channel:
//  - ODOM: Σ ← s² D Σ D, D = diag(s_x, s_y, s_θ) and s the scale of the
//    odometry as a whole (one of the two is 1), in the record's own frame
//    (the frame of the pose it starts from); correlations are kept. A graph
//    odometry factor composed of several records (online_slam.h) is
//    calibrated in the frame of its first pose, so where the heading turns
//    within one factor the two frames differ by that turn;
//  - VEL: var_v ← s_v² var_v, var_ω ← s_ω² var_ω, the scales of the
//    velocity channels (VelocityNoiseParts gives the calibration the
//    graph's odometry split into its σ_v and σ_ω parts). A calibration made
//    without them has x, y, θ scales instead: then s_v = s_x and s_ω = s_θ
//    (x along the path comes, to first order, from v, θ from ω) and the y
//    scale is not applied (y has no knob of its own in a unicycle);
//  - SCAN: var_r ← s_r² var_r, var_φ ← s_φ² var_φ, and an observation's own
//    covariance C ← D C D with D = diag(s_r, s_φ);
//  - everything else (truth, positions, landmarks, LASER scans) unchanged;
//    the result passes ValidateSensorLog whenever the input does.
// Thread-safety: stateless functions on plain data; safe to call
// concurrently.
#ifndef FULLSLAM_SLAM_LOG_NOISE_H_
#define FULLSLAM_SLAM_LOG_NOISE_H_

#include <cstddef>
#include <optional>

#include <Eigen/Core>

#include "fullslam/backend/noise_calibration.h"
#include "fullslam/common/status.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam {

// σ ratios (calibrated / stated) per channel.
struct LogNoiseScales {
  double odometry_x = 1.0, odometry_y = 1.0, odometry_theta = 1.0;  // ODOM records,
  double odometry = 1.0;                                            // and as a whole.
  double velocity_v = 1.0, velocity_omega = 1.0;                    // VEL records.
  double range = 1.0, bearing = 1.0;

  // Every scale finite and > 0; the error names the field and the value.
  Status Validate() const;
};

// The calibration's scales; a channel that was not estimable keeps 1, and
// the velocity scales fall back to x and θ as above, then to the odometry
// as a whole.
LogNoiseScales ScalesFromCalibration(const NoiseCalibration& calibration);

// The noise parts of `graph`'s odometry factors (the graph of an OnlineSlam
// run on `log`, online_slam.h: a pose per scan, or per motion record with
// `pose_per_motion`, the motion between two poses composed into the factor
// from pose k to k + 1): for each factor composed of VEL records only,
// Q_v and Q_ω, the covariance the commands' var_v alone and var_ω alone give
// it, propagated through the composition as OnlineSlam does (so that
// Q_v + Q_ω is the factor's covariance, less the variance floor), with the
// mean stated variance of the commands. Factors with an ODOM record get no
// parts. An error when the graph has no odometry factor where the log says
// there is one (a graph not made from this log).
Result<std::vector<FactorNoiseParts>> VelocityNoiseParts(const SensorLog& log,
                                                         const Graph& graph,
                                                         bool pose_per_motion);

// What a log states, RMS over its records (empty where it has none of them);
// VEL: the σ whose square the records add per second, √(Σ dt² var / Σ dt)
// (a white-noise log's density; empty when no VEL record has a dt).
struct LogNoiseModel {
  std::size_t odom_records = 0, vel_records = 0, scans = 0;
  std::size_t observations_with_covariance = 0;      // OBS lines with their own covariance.
  std::optional<double> sigma_v, sigma_omega;        // VEL: [m/s per √s], [rad/s per √s].
  std::optional<Eigen::Vector3d> odom_sigma;         // ODOM: x, y [m], θ [rad] per record.
  std::optional<double> sigma_range, sigma_bearing;  // SCAN variances: [m], [rad].
};
LogNoiseModel DescribeLogNoise(const SensorLog& log);

// The log with its noise scaled as above; InvalidArgument (naming the
// scale) for a scale that is not finite and positive.
Result<SensorLog> ScaleLogNoise(const SensorLog& log, const LogNoiseScales& scales);

}  // namespace fullslam

#endif  // FULLSLAM_SLAM_LOG_NOISE_H_
