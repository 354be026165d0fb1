#include "fullslam/eval/run_metrics.h"

#include <limits>
#include <set>

#include <Eigen/Cholesky>
#include <nlohmann/json.hpp>

namespace fullslam {

AteOptions LogAteOptions(bool position_reference) {
  AteOptions options;
  options.align = AlignMode::kSe2;
  if (position_reference) options.rejection = RejectionOptions();
  return options;
}

std::optional<AteStats> AteAgainstLog(const std::vector<TimedPosition>& estimate,
                                      const SensorLog& log,
                                      std::string* reference,
                                      Alignment* alignment) {
  std::vector<TimedPosition> truth, positions;
  for (const auto& r : log.records) {
    if (const auto* t = std::get_if<TruthRecord>(&r)) {
      truth.push_back({t->time_s, Eigen::Vector3d(t->pose.x(), t->pose.y(), 0.0)});
    } else if (const auto* p = std::get_if<PositionRecord>(&r)) {
      positions.push_back({p->time_s, Eigen::Vector3d(p->position.x(), p->position.y(), 0.0)});
    }
  }
  const bool use_positions = truth.empty();
  if (reference != nullptr) reference->clear();
  if (use_positions && positions.empty()) return std::nullopt;
  auto ate = AbsoluteTrajectoryError(
      estimate, use_positions ? positions : truth, LogAteOptions(use_positions), alignment);
  if (!ate.ok()) return std::nullopt;
  if (reference != nullptr) *reference = use_positions ? "position" : "truth";
  return std::move(ate).value();
}

namespace {

// MapErrorAgainstLog, and the alignment it used.
std::optional<ErrorStats> MapErrorByIdentity(const std::map<int, Eigen::Vector2d>& landmarks,
                                             const SensorLog& log,
                                             const Alignment* alignment,
                                             Alignment* used) {
  std::vector<Eigen::Vector3d> estimate, truth;
  for (const auto& [true_id, l] : landmarks) {
    auto it = log.landmarks.find(true_id);
    if (it == log.landmarks.end()) continue;
    estimate.emplace_back(l.x(), l.y(), 0.0);
    truth.emplace_back(it->second.x(), it->second.y(), 0.0);
  }
  if (estimate.empty()) return std::nullopt;
  Alignment a;
  if (alignment != nullptr) {
    a = *alignment;
  } else {
    auto fitted = Align(estimate, truth, AlignMode::kSe2);
    if (!fitted.ok()) return std::nullopt;
    a = *fitted;
  }
  std::vector<double> errors;
  for (std::size_t i = 0; i < estimate.size(); ++i) {
    errors.push_back((a.Apply(estimate[i]) - truth[i]).norm());
  }
  if (used != nullptr) *used = a;
  return Summarize(std::move(errors));
}

}  // namespace

std::optional<ErrorStats> MapErrorAgainstLog(const std::map<int, Eigen::Vector2d>& landmarks,
                                             const SensorLog& log,
                                             const Alignment* alignment) {
  return MapErrorByIdentity(landmarks, log, alignment, nullptr);
}

MapError EvaluateMap(const std::vector<MappedLandmark>& landmarks,
                     const SensorLog& log,
                     const Alignment* alignment) {
  MapError m;
  std::map<int, Eigen::Vector2d> by_truth;  // The first of each identity.
  for (const auto& l : landmarks) {
    if (l.true_id >= 0) by_truth.emplace(l.true_id, l.position);
  }
  Alignment a;
  m.by_identity = MapErrorByIdentity(by_truth, log, alignment, &a);
  // Without a trajectory alignment, the landmarks' own one (none: no score).
  if ((alignment == nullptr && !m.by_identity) || log.landmarks.empty()) return m;
  std::vector<double> errors;
  std::set<int> matched;
  for (const auto& l : landmarks) {
    const Eigen::Vector3d p = a.Apply(Eigen::Vector3d(l.position.x(), l.position.y(), 0.0));
    double best = std::numeric_limits<double>::infinity();
    int best_id = 0;
    for (const auto& [id, t] : log.landmarks) {
      const double d = (p.head<2>() - t).norm();
      if (d < best) best = d, best_id = id;
    }
    errors.push_back(best);
    matched.insert(best_id);
  }
  m.mapped = errors.size();
  m.true_matched = matched.size();
  if (!errors.empty()) m.all = Summarize(std::move(errors));
  return m;
}

std::string MapError::ToJson() const {
  nlohmann::json j;
  j["map_error"] = by_identity ? nlohmann::json::parse(by_identity->ToJson()) : nlohmann::json();
  j["map_error_all"] = nlohmann::json();
  if (all) {
    j["map_error_all"] = nlohmann::json::parse(all->ToJson());
    j["map_error_all"]["mapped_landmarks"] = mapped;
    j["map_error_all"]["true_landmarks_matched"] = true_matched;
  }
  return j.dump(2);
}

RunMetrics EvaluateRun(const EkfFrontEnd& frontend, const SensorLog& log) {
  RunMetrics m;
  std::vector<TimedPosition> estimate;
  for (const auto& e : frontend.trajectory()) {
    estimate.push_back({e.time_s, Eigen::Vector3d(e.pose.x(), e.pose.y(), 0.0)});
  }
  // NEES of the pose at TRUTH times (exact time match).
  std::size_t j = 0;
  const auto& trajectory = frontend.trajectory();
  double nees_sum = 0;
  for (const auto& r : log.records) {
    if (const auto* t = std::get_if<TruthRecord>(&r)) {
      while (j + 1 < trajectory.size() && trajectory[j].time_s < t->time_s) ++j;
      if (j < trajectory.size() && trajectory[j].time_s == t->time_s) {
        const Eigen::Vector3d e = trajectory[j].pose.Minus(t->pose);
        const double nees = Nees(e, trajectory[j].covariance);
        m.nees_pose.emplace_back(t->time_s, nees);
        nees_sum += nees;
      }
    }
  }
  if (!m.nees_pose.empty()) m.nees_pose_mean = nees_sum / static_cast<double>(m.nees_pose.size());
  m.ate = AteAgainstLog(estimate, log, &m.ate_reference);
  // Landmark NEES of the final confirmed map.
  const auto& landmarks = frontend.landmarks();
  double landmark_sum = 0;
  for (std::size_t k = 0; k < landmarks.size(); ++k) {
    const auto& l = landmarks[k];
    if (!l.confirmed || l.true_id < 0) continue;
    auto it = log.landmarks.find(l.true_id);
    if (it == log.landmarks.end()) continue;
    const Eigen::Vector2d e = frontend.ekf().landmark(static_cast<int>(k)) - it->second;
    landmark_sum += Nees(e, frontend.ekf().landmark_covariance(static_cast<int>(k)));
    ++m.nees_landmark_count;
  }
  if (m.nees_landmark_count > 0) {
    m.nees_landmark_mean = landmark_sum / static_cast<double>(m.nees_landmark_count);
  }
  // NIS and association quality.
  std::map<int, int> true_id_of_landmark;  // Stable id -> identity, over the whole run.
  bool have_ids = false;
  double nis_sum = 0;
  for (const auto& scan : frontend.scans()) {
    for (double nis : scan.nis) {
      m.nis.push_back(nis);
      nis_sum += nis;
    }
    for (const auto& [id, true_id] : scan.started) true_id_of_landmark[id] = true_id;
    for (const auto& d : scan.decisions) {
      if (d.true_id != kUnknownId) have_ids = true;
      m.ambiguous += d.ambiguous ? 1 : 0;
      m.created += d.created ? 1 : 0;
      if (d.truth_in_map) ++m.expected;
      if (d.landmark_id >= 0 && !d.created) {
        ++m.associations;
        auto it = true_id_of_landmark.find(d.landmark_id);
        if (d.true_id >= 0 && it != true_id_of_landmark.end() && it->second == d.true_id) {
          ++m.correct;
        }
      }
    }
  }
  if (!m.nis.empty()) m.nis_mean = nis_sum / static_cast<double>(m.nis.size());
  if (have_ids) {
    if (m.associations > 0)
      m.precision = static_cast<double>(m.correct) / static_cast<double>(m.associations);
    if (m.expected > 0) m.recall = static_cast<double>(m.correct) / static_cast<double>(m.expected);
  }
  return m;
}

}  // namespace fullslam
