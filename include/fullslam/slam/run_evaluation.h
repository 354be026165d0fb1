// fullslam/slam/run_evaluation.h
//
// How well an online run (online_slam.h) did against its log's truth, the
// figures `fullslam run` reports:
//  - ATE (SE2-aligned, eval/run_metrics.h's AteAgainstLog: the pairing rule
//    of `fullslam eval`, and against GPS the robust figures beside) of the
//    graph, the EKF and dead reckoning, all three sampled at the graph's pose
//    times (one per scan), so that each is paired with the same reference
//    samples (the EKF and dead reckoning also have a pose per motion record:
//    Victoria Park has 10 per scan, which would pair them with GPS fixes the
//    graph never sees);
//  - the map error of the graph's and the EKF's (confirmed) landmarks, by
//    identity and over every mapped landmark (EvaluateMap), after each
//    trajectory's alignment where both trajectories aligned, else after the
//    landmarks' own;
//  - association precision and recall of the graph's final decisions and
//    of the front end's, by one definition (association_score.h), where the
//    log has true ids; a graph landmark's identity (for the map error too)
//    is the true id most of its sightings carry;
//  - the front end's own figures (EvaluateRun).
// Thread-safety: a stateless function that only reads the run and the log;
// safe to call concurrently while no thread modifies them.
#ifndef FULLSLAM_SLAM_RUN_EVALUATION_H_
#define FULLSLAM_SLAM_RUN_EVALUATION_H_

#include <optional>
#include <string>

#include "fullslam/eval/association_score.h"
#include "fullslam/eval/metrics.h"
#include "fullslam/eval/run_metrics.h"
#include "fullslam/io/sensor_log.h"
#include "fullslam/slam/online_slam.h"

namespace fullslam {

struct OnlineRunEvaluation {
  std::string ate_reference;  // "truth", "position" or "" (none).
  // At the graph's pose times.
  std::optional<AteStats> graph_ate, ekf_ate, odometry_ate;
  // Whether the maps were scored after the trajectories' alignments ("map_alignment":
  // "trajectory") or their own ("landmarks").
  bool trajectory_aligned = false;
  MapError graph_map, ekf_map;
  std::optional<AssociationScore> graph_association, ekf_association;
  RunMetrics ekf;  // EvaluateRun: ATE over every EKF pose, NEES, NIS, association.

  // {"ate_reference", "map_alignment",
  //  "graph": {"ate_rmse", "ate", "map_error", "map_error_all", "precision",
  //            "recall", "association"},
  //  "ekf": {"ate_rmse", "ate", "ate_all_poses", "map_error", "map_error_all"},
  //  "odometry": {"ate_rmse", "ate"}}; a missing figure is null. Each "ate"
  //  is AteStats::ToJson (its "robust" block null against TRUTH poses).
  std::string ToJson() const;
};

// After slam.Finish().
OnlineRunEvaluation EvaluateOnlineRun(const OnlineSlam& slam, const SensorLog& log);

}  // namespace fullslam

#endif  // FULLSLAM_SLAM_RUN_EVALUATION_H_
