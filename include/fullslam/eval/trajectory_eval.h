// fullslam/eval/trajectory_eval.h
//
// One trajectory against a reference, as `fullslam eval` reports it: the
// trajectories read from TUM files or from a g2o graph's pose vertices
// (time = vertex id), the ATE after an alignment (auto: SE3 when either
// trajectory leaves the plane, else SE2) and the RPE over `rpe_delta`
// frames (absent, with the reason, when there are too few pairs).
// Thread-safety: stateless functions; safe to call concurrently.
#ifndef FULLSLAM_EVAL_TRAJECTORY_EVAL_H_
#define FULLSLAM_EVAL_TRAJECTORY_EVAL_H_

#include <optional>
#include <string>
#include <vector>

#include "fullslam/common/status.h"
#include "fullslam/eval/metrics.h"

namespace fullslam {

// A TUM file, or (a name ending in .g2o) a graph's pose vertices with
// values, sorted by id. Errors name the file (and line).
Result<std::vector<TimedPose>> ReadTrajectoryFile(const std::string& path);

// Every pose has z = 0 and rotates about z only.
bool IsPlanar(const std::vector<TimedPose>& poses);

struct TrajectoryEvalOptions {
  std::optional<AlignMode> align;  // nullopt: auto (SE3 off the plane, else SE2).
  int rpe_delta = 1;               // Frames (≥ 1).
  double max_dt_s = 0.01;          // Largest time difference when pairing (≥ 0).
};

struct TrajectoryEvaluation {
  AlignMode align = AlignMode::kSe2;  // As used.
  double scale = 1.0;                 // Of the alignment (1 but for sim3).
  ErrorStats ate;
  std::optional<RpeStats> rpe;
  std::string rpe_unavailable;  // Why there is no RPE, when there is none.
  int rpe_delta = 1;
  // {"align", "scale", "ate", "ate_rmse"[, "rpe_delta", "rpe_translation",
  // "rpe_rotation"]} (docs/formats.md).
  std::string ToJson() const;
};

Result<TrajectoryEvaluation> EvaluateTrajectory(const std::vector<TimedPose>& estimate,
                                                const std::vector<TimedPose>& truth,
                                                const TrajectoryEvalOptions& options);

}  // namespace fullslam

#endif  // FULLSLAM_EVAL_TRAJECTORY_EVAL_H_
