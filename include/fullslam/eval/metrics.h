// fullslam/eval/metrics.h
//
// Evaluation against ground truth: trajectory alignment (Umeyama's method
// through Eigen::umeyama: SE2, SE3, or with scale Sim3), the one rule that
// pairs an estimate with a reference by time (PairByTime), absolute
// trajectory error (ATE: RMSE, mean, median, 90th percentile, max of the
// aligned position errors) with blunder rejection against a position
// reference (RejectBlunders), RPE, landmark error after alignment, and
// chi-square consistency bounds (from Boost.Math) for NEES/NIS averages.
// Thread-safety: plain data and stateless functions; safe to call
// concurrently.
#ifndef FULLSLAM_EVAL_METRICS_H_
#define FULLSLAM_EVAL_METRICS_H_

#include <optional>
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

// Summary of a set of errors. The median and the 90th percentile interpolate
// linearly between order statistics (numpy's default, Hyndman & Fan type 7:
// the q-quantile of n sorted errors is at rank q·(n − 1)).
struct ErrorStats {
  std::size_t count = 0;
  double rmse = 0.0, mean = 0.0, median = 0.0, p90 = 0.0, max = 0.0;
  // {"count", "rmse", "mean", "median", "p90", "max"}.
  std::string ToJson() const;
};
// All zero for no errors.
ErrorStats Summarize(std::vector<double> errors);

// The q-quantile (0 ≤ q ≤ 1) of `values` as Summarize takes it (type 7); 0
// for none.
double Quantile(std::vector<double> values, double q);

// ---- Pairing an estimate with a reference by time ----
//
// The one rule every ATE, RPE and error-over-time figure in fullslam is
// computed with (`fullslam eval`, `ekf`, `run`, `plot`). Each reference
// sample, in order, is paired with the estimate at its time t:
//  1. the estimate sample nearest to t, when it is within `max_dt_s` of t
//     (of two equally near, the later) — evo's and the TUM tools' rule;
//  2. else the estimate linearly interpolated at t between the two
//     consecutive estimate samples around it (t_a < t < t_b), when they are
//     at most `max_gap_s` apart (a reference asynchronous with the estimate,
//     as GPS is with laser scans);
//  3. else nothing: the reference sample is left unpaired (outside the
//     estimate's time span, or in a longer gap of it).
// The reference decides where errors are measured: each of its samples
// counts at most once, an estimate sample may serve several, and two
// estimates sampled at the same times meet the same reference samples.
// max_gap_s = 0 turns interpolation off (evo's association, except that evo
// walks the shorter of the two trajectories).
struct PairingOptions {
  double max_dt_s = 0.01;  // [s], ≥ 0.
  double max_gap_s = 1.0;  // [s], ≥ 0.
  // Both finite and ≥ 0; the error names the option.
  Status Validate() const;
};

// The estimate at reference sample `reference`: (1 − weight)·estimate[before]
// + weight·estimate[after] (rule 1: before == after, weight 0).
struct TimePair {
  std::size_t reference = 0;
  std::size_t before = 0, after = 0;
  double weight = 0.0;  // In [0, 1).
};

// The pairs, in reference order; none where either trajectory is empty.
// Errors: invalid options, a time that is not finite, or times that go
// backwards (equal times are allowed); each names the trajectory and sample.
Result<std::vector<TimePair>> PairByTime(const std::vector<double>& estimate_times,
                                         const std::vector<double>& reference_times,
                                         const PairingOptions& options);

// The estimate's positions at the paired reference samples, beside those.
struct PairedPositions {
  std::vector<double> times;  // Of the paired reference samples.
  std::vector<Eigen::Vector3d> estimate, reference;
  std::size_t unpaired = 0;  // Reference samples left without an estimate.
};
// PairByTime on the samples' times, the estimate interpolated where rule 2
// applies. Errors as PairByTime's.
Result<PairedPositions> PairPositions(const std::vector<TimedPosition>& estimate,
                                      const std::vector<TimedPosition>& reference,
                                      const PairingOptions& options);

// ---- Robust ATE: rejecting blunders of a position reference ----
//
// A reference such as GPS has blunders (multipath, a fix tens of metres
// off) that an alignment and an RMSE take at face value. The rule, after
// the alignment A fitted on every paired sample:
//  - residuals e_i = ‖A(x_i) − g_i‖ of every paired sample;
//  - σ̂ = max(1.4826 · MAD(e), min_sigma), MAD(e) = median |e_i − median(e)|
//    (1.4826 makes σ̂ the standard deviation for Gaussian data; the floor
//    keeps a perfect fit, whose residuals are rounding noise, from
//    rejecting anything);
//  - kept: e_i ≤ median(e) + k·σ̂; A is refitted on the kept samples and the
//    residuals of all are taken again, until the kept set repeats or after
//    `max_rounds` refits.
// k = 5 puts the bound at 4.5 σ of 2D Gaussian noise (a Rayleigh norm), where
// a sample without blunder falls beyond it with probability 4·10⁻⁵. Since
// the bound is at least the median, at least half of the samples are kept;
// a round whose kept set is too small to fit stops at the previous set. The
// residual cannot tell a reference blunder from an estimate that is as far
// off (a drifting estimate loses its worst stretch too), which is why the
// plain figures are reported beside. Deterministic: the same input gives
// the same figures.
struct RejectionOptions {
  double k = 5.0;           // > 0.
  int max_rounds = 10;      // Refits after the first fit, ≥ 1.
  double min_sigma = 1e-6;  // [m], > 0.
  Status Validate() const;
};

// The kept set is always the one `alignment` was fitted on (every pair when
// nothing was rejected). converged: under that fit, the kept samples are
// exactly those within `threshold`; otherwise the iteration stopped
// (max_rounds, or a set too small to fit) and a few may lie on the other
// side of it.
struct RobustAte {
  ErrorStats kept;           // Of the kept samples, under `alignment`.
  std::size_t rejected = 0;  // Paired samples not kept.
  double threshold = 0.0;    // The last bound, median(e) + k·σ̂ [m].
  int rounds = 0;            // Refits run.
  bool converged = false;
  Alignment alignment;  // Fitted on the kept samples.
  std::string rule;     // The rule in words, with k and max_rounds.
  // {"count", "rmse", "mean", "median", "p90", "max" (of the kept samples),
  //  "rejected", "threshold", "rounds", "converged", "rule"}.
  std::string ToJson() const;
};

// The rule above on paired points. Errors: fewer points than `mode` needs,
// a point that is not finite, invalid options.
Result<RobustAte> RejectBlunders(const std::vector<Eigen::Vector3d>& estimate,
                                 const std::vector<Eigen::Vector3d>& reference,
                                 AlignMode mode,
                                 const RejectionOptions& options);

// An ATE: the error block of every paired sample (after the fit on all of
// them), the reference samples left unpaired, and the robust figures where
// they were asked for.
struct AteStats : ErrorStats {
  std::size_t unpaired = 0;
  std::optional<RobustAte> robust;
  // The error block, "unpaired" and "robust" (RobustAte::ToJson, or null).
  std::string ToJson() const;
};

struct AteOptions {
  AlignMode align = AlignMode::kSe2;
  PairingOptions pairing;
  std::optional<RejectionOptions> rejection;  // Robust figures beside, when set.
};

// ATE of the paired, aligned positions. Errors: invalid options, times as
// PairByTime's, no pair, too few for the alignment, a position that is not
// finite; never a NaN figure.
Result<AteStats> AbsoluteTrajectoryError(const std::vector<TimedPosition>& estimate,
                                         const std::vector<TimedPosition>& reference,
                                         const AteOptions& options,
                                         Alignment* alignment = nullptr);

// The aligned position error ‖A(x_est) − x_gt‖ at each paired reference
// time, with the alignment AbsoluteTrajectoryError fits on every pair (their
// RMSE is its plain ATE): the error over time, for plots.
struct TimedError {
  double time_s = 0.0;
  double error = 0.0;
};
Result<std::vector<TimedError>> PositionErrorOverTime(const std::vector<TimedPosition>& estimate,
                                                      const std::vector<TimedPosition>& truth,
                                                      AlignMode mode,
                                                      const PairingOptions& pairing);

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

// Relative pose error over `delta` frames: for the paired reference samples
// (PairByTime; the estimate interpolated where rule 2 applies, rotations by
// slerp) i and j = i + delta, E = (G_i⁻¹ G_j)⁻¹ (X_i⁻¹ X_j); translation
// ‖t_E‖, rotation the angle of R_E. Needs no alignment (it is invariant to
// one).
Result<RpeStats> RelativePoseError(const std::vector<TimedPose>& estimate,
                                   const std::vector<TimedPose>& truth,
                                   int delta,
                                   const PairingOptions& pairing);

// Two-sided bounds for the average of `runs` chi-square values of `dof`
// degrees of freedom at `probability` (0.95: the 95% interval):
// [χ²_{runs·dof}((1−p)/2), χ²_{runs·dof}((1+p)/2)] / runs.
std::pair<double, double> ChiSquareBounds(int dof, int runs, double probability);

// The NEES eᵀ P⁻¹ e of an error under its claimed covariance; +∞ when P is
// not positive definite (a filter that claims no uncertainty along some
// direction: a particle set collapsed onto one pose, say). An LDLᵀ solve of
// such a P gave values of either sign, 10¹⁶ and beyond, from rounding alone.
double Nees(const Eigen::VectorXd& error, const Eigen::MatrixXd& covariance);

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
