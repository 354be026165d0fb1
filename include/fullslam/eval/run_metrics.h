// fullslam/eval/run_metrics.h
//
// How well a front-end run did, against the log's truth where it has some:
//  - ATE of the filter's trajectory (SE2-aligned) against TRUTH poses, or
//    against POSITION records (GPS, with blunders rejected beside the plain
//    figures) when there is no TRUTH;
//  - NEES of the robot pose at every TRUTH time (3 dof; no alignment: the
//    filter starts at the log's START, the truth's frame) and of each final
//    confirmed landmark with a true position (2 dof);
//  - NIS of every correction (2 dof);
//  - association precision (correct / made) and recall (correct / those that
//    should have been made: observations of a true landmark already in the
//    map), where the log has true ids. A landmark's identity is the true id
//    of the observation that created it;
//  - map error, by identity and over every mapped landmark (EvaluateMap).
// Thread-safety: stateless functions that only read their arguments; safe
// to call concurrently while no thread modifies those.
#ifndef FULLSLAM_EVAL_RUN_METRICS_H_
#define FULLSLAM_EVAL_RUN_METRICS_H_

#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "fullslam/eval/metrics.h"
#include "fullslam/frontend/ekf_frontend.h"

namespace fullslam {

struct RunMetrics {
  std::optional<AteStats> ate;                       // [m]
  std::string ate_reference;                         // "truth", "position" or "".
  std::vector<std::pair<double, double>> nees_pose;  // (time, NEES).
  std::optional<double> nees_pose_mean;
  std::optional<double> nees_landmark_mean;
  std::size_t nees_landmark_count = 0;
  std::vector<double> nis;
  std::optional<double> nis_mean;
  std::optional<double> precision, recall;
  std::size_t associations = 0, correct = 0, expected = 0;
  std::size_t ambiguous = 0, created = 0;
};

RunMetrics EvaluateRun(const EkfFrontEnd& frontend, const SensorLog& log);

// How a log's reference scores a trajectory: SE2 alignment, the default
// pairing (PairingOptions: the same rule and tolerances as `fullslam eval`),
// and against a position reference (GPS) the default blunder rejection
// (RejectionOptions) beside the plain figures.
AteOptions LogAteOptions(bool position_reference);

// ATE of `estimate` against the log's TRUTH poses, or against its POSITION
// records (GPS, with the robust figures) when it has no truth, under
// LogAteOptions; `reference` gets "truth", "position" or "" (none, or no
// pair). The one definition the EKF, the graph and dead reckoning are all
// measured with.
std::optional<AteStats> AteAgainstLog(const std::vector<TimedPosition>& estimate,
                                      const SensorLog& log,
                                      std::string* reference = nullptr,
                                      Alignment* alignment = nullptr);

// Map error of landmarks whose true id is known: ‖A(l) − l_true‖ over
// `landmarks` (true id → estimate) that the log has a true position for. A
// is `alignment` (the trajectory's, from AteAgainstLog) or, when null (a
// log without trajectory truth, e.g. UTIAS here), the SE2 alignment of the
// matched landmarks themselves.
std::optional<ErrorStats> MapErrorAgainstLog(const std::map<int, Eigen::Vector2d>& landmarks,
                                             const SensorLog& log,
                                             const Alignment* alignment);

// A landmark of an estimated map, with its identity where known (the true
// id of the observation that created it; negative: unknown).
struct MappedLandmark {
  Eigen::Vector2d position = Eigen::Vector2d::Zero();
  int true_id = -1;
};

// Map error two ways, after one alignment A (as MapErrorAgainstLog picks
// it: the trajectory's, or that of the identified landmarks):
//  - by identity: ‖A(l) − l_true‖ for the first mapped landmark of each true
//    id the log has a position for (a second copy of a landmark is not
//    counted: this is the error of the landmarks found);
//  - over every mapped landmark: each against its nearest true landmark,
//    copies counted (this is the error of the map as drawn).
struct MapError {
  std::optional<ErrorStats> by_identity;
  std::optional<ErrorStats> all;
  std::size_t mapped = 0;        // Mapped landmarks scored in `all`.
  std::size_t true_matched = 0;  // Distinct true landmarks nearest to one of them.

  // {"map_error": {count, rmse, mean, median, max} or null,
  //  "map_error_all": {... as map_error, mapped_landmarks,
  //  true_landmarks_matched} or null}.
  std::string ToJson() const;
};
MapError EvaluateMap(const std::vector<MappedLandmark>& landmarks,
                     const SensorLog& log,
                     const Alignment* alignment);

}  // namespace fullslam

#endif  // FULLSLAM_EVAL_RUN_METRICS_H_
