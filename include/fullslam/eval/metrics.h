// fullslam/eval/metrics.h
//
// Evaluation against ground truth: trajectory alignment (Umeyama's method
// through Eigen::umeyama: SE2, SE3, or with scale Sim3), absolute trajectory
// error (ATE: RMSE, mean, median, max of the aligned position errors),
// landmark error after alignment, and chi-square consistency bounds (from
// Boost.Math) for NEES/NIS averages.
// Thread-safety: plain data and stateless functions; safe to call
// concurrently.
#ifndef FULLSLAM_EVAL_METRICS_H_
#define FULLSLAM_EVAL_METRICS_H_

#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "fullslam/common/status.h"

namespace fullslam {

enum class AlignMode { kNone, kSe2, kSe3, kSim3 };
const char* ToString(AlignMode mode);
Result<AlignMode> AlignModeFromString(const std::string& name);

struct TimedPosition {
  double time_s = 0.0;
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // z = 0 in 2D.
};

// x_gt ≈ scale · R x_est + t.
struct Alignment {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  double scale = 1.0;
  Eigen::Vector3d Apply(const Eigen::Vector3d& p) const {
    return scale * (rotation * p) + translation;
  }
};

// The alignment of `estimate` onto `truth` (paired point sets). kSe2 fits a
// rotation about z and a translation in the plane.
Result<Alignment> Align(const std::vector<Eigen::Vector3d>& estimate,
                        const std::vector<Eigen::Vector3d>& truth,
                        AlignMode mode);

struct ErrorStats {
  std::size_t count = 0;
  double rmse = 0.0, mean = 0.0, median = 0.0, max = 0.0;
  // {"count", "rmse", "mean", "median", "max"}.
  std::string ToJson() const;
};
ErrorStats Summarize(std::vector<double> errors);

// Pairs estimate and truth samples whose times differ by at most
// `max_dt_s` (each truth sample with its nearest estimate).
void AssociateByTime(const std::vector<TimedPosition>& estimate,
                     const std::vector<TimedPosition>& truth,
                     double max_dt_s,
                     std::vector<Eigen::Vector3d>* est_out,
                     std::vector<Eigen::Vector3d>* gt_out);

// ATE of the associated, aligned positions.
Result<ErrorStats> AbsoluteTrajectoryError(const std::vector<TimedPosition>& estimate,
                                           const std::vector<TimedPosition>& truth,
                                           AlignMode mode,
                                           double max_dt_s,
                                           Alignment* alignment = nullptr);

// The aligned position error ‖A(x_est) − x_gt‖ at each associated truth
// time, with the alignment AbsoluteTrajectoryError fits (their RMSE is its
// ATE): the error over time, for plots.
struct TimedError {
  double time_s = 0.0;
  double error = 0.0;
};
Result<std::vector<TimedError>> PositionErrorOverTime(const std::vector<TimedPosition>& estimate,
                                                      const std::vector<TimedPosition>& truth,
                                                      AlignMode mode,
                                                      double max_dt_s);

// A pose with its time stamp (2D poses as Pose3 about z).
struct TimedPose {
  double time_s = 0.0;
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
};

// A 2D pose (x, y, θ) as a TimedPose: a rotation by θ about z.
TimedPose TimedPose2d(double time_s, double x, double y, double theta_rad);

struct RpeStats {
  ErrorStats translation;  // [m] per `delta` frames.
  ErrorStats rotation;     // [rad]
};

// Relative pose error over `delta` frames: for truth-associated pairs (i,
// i + delta), E = (G_i⁻¹ G_j)⁻¹ (X_i⁻¹ X_j); translation ‖t_E‖, rotation
// the angle of R_E. Needs no alignment (it is invariant to one).
Result<RpeStats> RelativePoseError(const std::vector<TimedPose>& estimate,
                                   const std::vector<TimedPose>& truth,
                                   int delta,
                                   double max_dt_s);

// Two-sided bounds for the average of `runs` chi-square values of `dof`
// degrees of freedom at `probability` (0.95: the 95% interval):
// [χ²_{runs·dof}((1−p)/2), χ²_{runs·dof}((1+p)/2)] / runs.
std::pair<double, double> ChiSquareBounds(int dof, int runs, double probability);

// A Monte Carlo consistency summary: per step, the average over runs of a
// chi-square statistic (NEES/NIS) and whether it lies in its two-sided
// bounds for that many runs.
struct MonteCarloSummary {
  std::vector<double> average;      // Per step.
  std::vector<int> runs;            // Runs that had the step.
  double lower = 0.0, upper = 0.0;  // Bounds for the full run count.
  double fraction_inside = 0.0;
  double overall_average = 0.0;  // Of all steps.
};
// `series[r][k]`: run r, step k (runs may have different lengths).
MonteCarloSummary SummarizeMonteCarlo(const std::vector<std::vector<double>>& series,
                                      int dof,
                                      double probability = 0.95);

// Landmark error: each estimated landmark matched to the nearest true one
// (after `alignment`), unique matches within `max_distance`.
struct LandmarkErrorStats {
  ErrorStats error;           // [m] over matched landmarks.
  std::size_t unmatched = 0;  // Estimated landmarks with no true one close enough.
};
LandmarkErrorStats LandmarkError(const std::vector<Eigen::Vector2d>& estimate,
                                 const std::vector<Eigen::Vector2d>& truth,
                                 const Alignment& alignment,
                                 double max_distance);

}  // namespace fullslam

#endif  // FULLSLAM_EVAL_METRICS_H_
