// fullslam/eval/trajectory_eval.h
//
// One trajectory against a reference, as `fullslam eval` reports it: the
// trajectories read from TUM files or from a g2o graph's pose vertices
// (time = vertex id), paired by metrics.h's PairByTime, the ATE after an
// alignment (auto: SE3 when either trajectory leaves the plane, else SE2),
// with blunders rejected beside the plain figures against a position
// reference, and the RPE over `rpe_delta` frames (absent, with the reason,
// when there are too few pairs).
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

// A reference with positions only: at least one pose, every rotation
// exactly the identity (what `fullslam ekf` and `run` write in truth.tum for
// a log's POSITION records, e.g. GPS).
bool IsPositionReference(const std::vector<TimedPose>& poses);

struct TrajectoryEvalOptions {
  std::optional<AlignMode> align;  // nullopt: auto (SE3 off the plane, else SE2).
  int rpe_delta = 1;               // Frames (≥ 1).
  PairingOptions pairing;          // metrics.h's one pairing rule.
  // k of the blunder rejection (RejectionOptions): nullopt: the default k
  // against a position reference (IsPositionReference), none against poses;
  // 0: none; > 0: that k against either.
  std::optional<double> reject_mad_k;
};

struct TrajectoryEvaluation {
  AlignMode align = AlignMode::kSe2;  // As used.
  double scale = 1.0;                 // Of the alignment (1 but for sim3).
  bool position_reference = false;    // IsPositionReference(truth).
  AteStats ate;                       // With `robust` where rejection ran.
  std::optional<RpeStats> rpe;
  std::string rpe_unavailable;  // Why there is no RPE, when there is none.
  int rpe_delta = 1;
  // {"align", "scale", "reference" ("pose" or "position"), "ate"
  // (AteStats::ToJson), "ate_rmse"[, "rpe_delta", "rpe_translation",
  // "rpe_rotation"]} (docs/formats.md).
  std::string ToJson() const;
};

// Errors: invalid options, no pair, too few pairs for the alignment, a
// position that is not finite.
Result<TrajectoryEvaluation> EvaluateTrajectory(const std::vector<TimedPose>& estimate,
                                                const std::vector<TimedPose>& truth,
                                                const TrajectoryEvalOptions& options);

}  // namespace fullslam

#endif  // FULLSLAM_EVAL_TRAJECTORY_EVAL_H_
