// fullslam/slam/consistency.h
//
// A Monte Carlo consistency campaign: NEES of the EKF and of the graph (its
// marginal covariances) on simulated runs. Run r uses seed `seed + r` (each
// run its own world, route and noise); at every periodic solve the newest
// pose's error against the truth is weighed by the EKF's covariance and by
// the graph's marginal (3 dof), and at the end every landmark's by both
// (2 dof). Averages over runs are compared with their two-sided chi-square
// bounds (eval/metrics.h). What `fullslam consistency` runs and reports.
// With `filters`, every listed online estimator (estimators/) also runs on
// each run's log behind the same front end, and is scored the same way at
// the same times, with its ATE, map error and run time (`estimators`).
// Two landmark tests per estimator: the per-landmark average NEES with a
// band from the M per-run averages (mean ± 1.96 standard errors — the
// landmarks of one run share its pose error, so they are not independent
// draws), and the joint test: per run eᵀ P⁻¹ e over all its landmarks with
// their full joint covariance, χ²(2L), summed over the runs against the
// χ²(Σ 2L) bounds (reported per degree of freedom).
// A campaign is the sum of independent runs: RunConsistencyRun computes one
// (everything the statistics are sums of, storable exactly as JSON) and
// SummarizeConsistencyRuns sums them in run order. RunConsistencyCampaign is
// the two in one process; campaign/ runs the runs as shards of a campaign
// elsewhere (other processes, a Slurm cluster) and sums the same records,
// so every executor gives the same figures to the last bit.
// Thread-safety: stateless; campaigns may run concurrently. The callbacks
// (keep_going, progress) are called on the thread that runs the campaign.
#ifndef FULLSLAM_SLAM_CONSISTENCY_H_
#define FULLSLAM_SLAM_CONSISTENCY_H_

#include <cstdint>
#include <functional>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "fullslam/common/status.h"
#include "fullslam/estimators/estimator_factory.h"
#include "fullslam/eval/metrics.h"
#include "fullslam/frontend/association.h"
#include "fullslam/sim/simulator.h"

namespace fullslam {

struct CampaignOptions {
  WorldType world = WorldType::kUniform;
  int runs = 20;
  std::uint64_t seed = 1;
  int steps = 300;       // Per run.
  int solve_every = 10;  // Graph solve (and NEES sample) every K steps.
  // Every simulated noise sigma (odometry, range, bearing) times this; the
  // log carries the scaled noise, so the estimators are told the truth.
  double noise_scale = 1.0;
  AssociationMethod association = AssociationMethod::kKnown;
  double probability = 0.95;  // Of the two-sided chi-square bounds.
  // Online estimators scored beside the graph (may include kEkf again).
  std::vector<EstimatorKind> filters;
  EstimatorOptions filter_options;  // Their options (kind is set per filter).
  // Asked between solver iterations; false stops the campaign (an error).
  std::function<bool()> keep_going;
  // After each run: (runs done, runs).
  std::function<void(int, int)> progress;

  Status Validate() const;
};

struct ConsistencyCampaign {
  CampaignOptions options;
  // A run that failed (its graph marginal rank-deficient, for instance): it
  // is left out of every statistic below, which are over the others.
  struct FailedRun {
    int run = 0;
    std::uint64_t seed = 0;
    std::string reason;
  };
  std::vector<FailedRun> failed_runs;
  int succeeded_runs = 0;
  std::vector<double> step_times_s;        // Of the first successful run's NEES samples.
  MonteCarloSummary ekf_pose, graph_pose;  // 3 dof, per sample step.
  std::size_t landmark_count = 0;          // Over all runs.
  double ekf_landmark_nees = 0.0, graph_landmark_nees = 0.0;  // Averages (2 dof).
  double landmark_lower = 0.0, landmark_upper = 0.0;          // Their bounds.

  // One estimator's scores (the filters in order, then "graph").
  struct EstimatorScores {
    std::string name;
    MonteCarloSummary pose;          // 3 dof, at the graph's sample times.
    double landmark_nees = 0.0;      // Average over every landmark of every run.
    double run_average_mean = 0.0;   // Mean of the per-run averages …
    double run_average_lower = 0.0;  // … and its band (± 1.96 standard errors).
    double run_average_upper = 0.0;
    double joint_nees_per_dof = 0.0;              // Σ_r e_rᵀ P_r⁻¹ e_r / Σ_r 2L_r.
    double joint_lower = 0.0, joint_upper = 0.0;  // χ²(Σ 2L) bounds per dof.
    double ate_rmse = 0.0;                        // Mean over runs of the position RMSE.
    double map_rmse = 0.0;                        // Mean over runs of the landmark RMSE.
    double time_s = 0.0;                          // Mean run time of the estimator.
  };
  std::vector<EstimatorScores> estimators;

  // {"world", "runs", "succeeded_runs", "failed_runs": {"count", "runs":
  //  [{"run", "seed", "reason"}]}, "seed", "steps", "solve_every", "association",
  //  "probability", "step_times_s", "pose_nees": {"ekf", "graph"} each
  //  {"dof", "average", "runs", "lower", "upper", "fraction_inside",
  //  "overall_average"}, "landmark_nees": {"count", "ekf", "graph",
  //  "lower", "upper"}, "estimators": [{"name", "pose_nees": {…},
  //  "landmark_nees", "run_average": {"mean", "lower", "upper"}, "joint":
  //  {"nees_per_dof", "lower", "upper"}, "ate_rmse", "map_rmse", "time_s"}]}
  // ("noise_scale" too where it is not 1). Without `times`, no "time_s":
  // the figures that are the same on every machine and every rerun.
  std::string ToJson(bool times = true) const;
  // "time_s,ekf_nees,graph_nees,lower,upper" per sample step.
  void WriteCsv(std::ostream& out) const;
  // "time_s,<name>..." per sample step: each estimator's average pose NEES.
  void WriteEstimatorsCsv(std::ostream& out) const;
};

// One estimator's figures on one run.
struct ConsistencyRunScores {
  std::vector<double> pose;       // NEES at the sample times.
  std::vector<double> landmarks;  // NEES per landmark.
  double joint = 0.0;             // eᵀ P⁻¹ e over all landmarks jointly …
  int joint_dof = 0;              // … with 2L dof.
  double ate = 0.0, map = 0.0;    // Position RMSE and landmark RMSE [m].
  double time_s = 0.0;            // Wall time of the estimator's run.
};

// What one run adds to the campaign.
struct ConsistencyRun {
  std::vector<double> ekf, graph, times;               // Pose NEES at the solves; their times.
  std::vector<double> ekf_landmarks, graph_landmarks;  // Per landmark.
  std::vector<ConsistencyRunScores> filters;           // CampaignOptions::filters.
  ConsistencyRunScores graph_scores;                   // With filters only.

  // Exact: every double written so that it reads back to the same bits
  // (non-finite ones as the strings "nan", "inf", "-inf").
  std::string ToJson() const;
  // Errors name the missing or ill-typed field.
  static Result<ConsistencyRun> FromJson(const std::string& text);
};

// Run `run` of the campaign (seed options.seed + run). An error is that
// run's failure (a rank-deficient marginal, say), or kCancelled.
Result<ConsistencyRun> RunConsistencyRun(const CampaignOptions& options, int run);

// A run's outcome: its figures, or why it failed.
struct ConsistencyRunOutcome {
  int run = 0;
  std::optional<ConsistencyRun> result;
  std::string failure;  // When !result.
};
// The campaign's statistics from its runs' outcomes, taken in the order
// given (the campaign's: run 0 first). options.runs is the campaign's size;
// runs not among the outcomes are neither succeeded nor failed. An error
// when no outcome succeeded (naming the first failure).
Result<ConsistencyCampaign> SummarizeConsistencyRuns(
    const CampaignOptions& options, const std::vector<ConsistencyRunOutcome>& outcomes);

// A run that fails is recorded in failed_runs and the campaign goes on; it
// is an error only when every run failed (naming the first: "every run
// failed; run 0 (seed 17): ...") or when keep_going stopped it ("run 3: ...").
Result<ConsistencyCampaign> RunConsistencyCampaign(const CampaignOptions& options);

}  // namespace fullslam

#endif  // FULLSLAM_SLAM_CONSISTENCY_H_
