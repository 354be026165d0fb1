// fullslam/slam/consistency.h
//
// A Monte Carlo consistency campaign: NEES of the EKF and of the graph (its
// marginal covariances) on simulated runs. Run r uses seed `seed + r` (each
// run its own world, route and noise); at every periodic solve the newest
// pose's error against the truth is weighed by the EKF's covariance and by
// the graph's marginal (3 dof), and at the end every landmark's by both
// (2 dof). Averages over runs are compared with their two-sided chi-square
// bounds (eval/metrics.h). What `fullslam consistency` runs and reports.
// Thread-safety: stateless; campaigns may run concurrently. The callbacks
// (keep_going, progress) are called on the thread that runs the campaign.
#ifndef FULLSLAM_SLAM_CONSISTENCY_H_
#define FULLSLAM_SLAM_CONSISTENCY_H_

#include <cstdint>
#include <functional>
#include <ostream>
#include <string>
#include <vector>

#include "fullslam/common/status.h"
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
  AssociationMethod association = AssociationMethod::kKnown;
  double probability = 0.95;  // Of the two-sided chi-square bounds.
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

  // {"world", "runs", "succeeded_runs", "failed_runs": {"count", "runs":
  //  [{"run", "seed", "reason"}]}, "seed", "steps", "solve_every", "association",
  //  "probability", "step_times_s", "pose_nees": {"ekf", "graph"} each
  //  {"dof", "average", "runs", "lower", "upper", "fraction_inside",
  //  "overall_average"}, "landmark_nees": {"count", "ekf", "graph",
  //  "lower", "upper"}}.
  std::string ToJson() const;
  // "time_s,ekf_nees,graph_nees,lower,upper" per sample step.
  void WriteCsv(std::ostream& out) const;
};

// A run that fails is recorded in failed_runs and the campaign goes on; it
// is an error only when every run failed (naming the first: "every run
// failed; run 0 (seed 17): ...") or when keep_going stopped it ("run 3: ...").
Result<ConsistencyCampaign> RunConsistencyCampaign(const CampaignOptions& options);

}  // namespace fullslam

#endif  // FULLSLAM_SLAM_CONSISTENCY_H_
