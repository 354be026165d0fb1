// fullslam/eval/outlier_eval.h
//
// How well a robust back end told false loop closures from true ones,
// against a list of the known false ones (what `fullslam corrupt --labels`
// writes): a detection is a loop closure classified outlier; it is a true
// positive when the pair is on the list. Loop closures are unordered pairs
// of keys ("3 7" and "7 3" are the same one). Plain data in, plain data out:
// nothing here knows the optimiser.
// Thread-safety: stateless functions; safe to call concurrently.
#ifndef FULLSLAM_EVAL_OUTLIER_EVAL_H_
#define FULLSLAM_EVAL_OUTLIER_EVAL_H_

#include <cstddef>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "fullslam/common/status.h"
#include "fullslam/graph/graph.h"

namespace fullslam {

// One loop closure's verdict: its two keys and whether it was kept.
struct LoopClosureVerdict {
  Key from = 0;
  Key to = 0;
  bool inlier = true;
};

// A file of known false loop closures: "i j" per line; empty lines and
// lines starting with '#' are skipped. Errors name the file and line.
Result<std::vector<std::pair<Key, Key>>> ReadTrueOutliers(const std::string& path);

struct OutlierEvaluation {
  std::size_t known_false = 0;      // Distinct pairs on the list.
  std::size_t true_positives = 0;   // Rejected and on the list.
  std::size_t false_positives = 0;  // Rejected, not on the list.
  std::size_t false_negatives = 0;  // Kept, on the list.
  // TP / (TP + FP) and TP / (TP + FN); empty where the denominator is 0.
  std::optional<double> precision, recall;

  // {"known_false", "true_positives", "false_positives", "false_negatives",
  //  "precision", "recall"} (null where empty).
  std::string ToJson() const;
};

OutlierEvaluation EvaluateOutliers(const std::vector<LoopClosureVerdict>& loop_closures,
                                   const std::vector<std::pair<Key, Key>>& true_outliers);

}  // namespace fullslam

#endif  // FULLSLAM_EVAL_OUTLIER_EVAL_H_
