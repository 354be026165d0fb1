#include "fullslam/eval/outlier_eval.h"

#include <algorithm>
#include <fstream>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "fullslam/io/data_lines.h"

namespace fullslam {

Result<std::vector<std::pair<Key, Key>>> ReadTrueOutliers(const std::string& path) {
  std::vector<std::pair<Key, Key>> out;
  const Status read = ForEachDataLine(path, [&](std::size_t n, const std::string& line) {
    std::istringstream fields(line);
    Key a = 0, b = 0;
    if (!(fields >> a >> b)) {
      return Status::ParseError(path + ":" + std::to_string(n) + ": expected 'i j'");
    }
    out.emplace_back(a, b);
    return Status::Ok();
  });
  if (!read.ok()) return read;
  return out;
}

OutlierEvaluation EvaluateOutliers(const std::vector<LoopClosureVerdict>& loop_closures,
                                   const std::vector<std::pair<Key, Key>>& true_outliers) {
  std::set<std::pair<Key, Key>> known;
  for (const auto& [a, b] : true_outliers) known.emplace(std::min(a, b), std::max(a, b));
  OutlierEvaluation e;
  e.known_false = known.size();
  for (const auto& c : loop_closures) {
    const bool is_false = known.count({std::min(c.from, c.to), std::max(c.from, c.to)}) != 0;
    e.true_positives += !c.inlier && is_false;
    e.false_positives += !c.inlier && !is_false;
    e.false_negatives += c.inlier && is_false;
  }
  if (e.true_positives + e.false_positives > 0) {
    e.precision = static_cast<double>(e.true_positives) /
                  static_cast<double>(e.true_positives + e.false_positives);
  }
  if (e.true_positives + e.false_negatives > 0) {
    e.recall = static_cast<double>(e.true_positives) /
               static_cast<double>(e.true_positives + e.false_negatives);
  }
  return e;
}

std::string OutlierEvaluation::ToJson() const {
  auto maybe = [](const std::optional<double>& v) {
    return v ? nlohmann::json(*v) : nlohmann::json();
  };
  nlohmann::json j;
  j["known_false"] = known_false;
  j["true_positives"] = true_positives;
  j["false_positives"] = false_positives;
  j["false_negatives"] = false_negatives;
  j["precision"] = maybe(precision);
  j["recall"] = maybe(recall);
  return j.dump(2);
}

}  // namespace fullslam
