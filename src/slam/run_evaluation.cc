#include "fullslam/slam/run_evaluation.h"

#include <map>
#include <set>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

namespace fullslam {
namespace {

std::vector<TimedPosition> Positions(const std::vector<TimedPose>& poses) {
  std::vector<TimedPosition> out;
  out.reserve(poses.size());
  for (const auto& p : poses) out.push_back({p.time_s, p.translation});
  return out;
}

std::vector<TimedPosition> EkfPositions(const EkfFrontEnd& frontend) {
  std::vector<TimedPosition> out;
  out.reserve(frontend.trajectory().size());
  for (const auto& e : frontend.trajectory()) {
    out.push_back({e.time_s, Eigen::Vector3d(e.pose.x(), e.pose.y(), 0.0)});
  }
  return out;
}

// The samples of `positions` at one of `times`.
std::vector<TimedPosition> AtTimes(const std::vector<TimedPosition>& positions,
                                   const std::set<double>& times) {
  std::vector<TimedPosition> out;
  for (const auto& p : positions) {
    if (times.count(p.time_s) != 0) out.push_back(p);
  }
  return out;
}

std::vector<AssignedObservation> GraphObservations(const OnlineSlam& slam) {
  std::vector<AssignedObservation> out;
  for (const auto& a : slam.GraphAssignments()) {
    AssignedObservation o;
    o.true_id = a.true_id;
    if (a.landmark) o.landmark = *a.landmark;
    out.push_back(o);
  }
  return out;
}

// The EKF's confirmed landmarks and the graph's, each with its identity.
void MappedLandmarks(const OnlineSlam& slam,
                     const std::map<long long, int>& graph_identity,
                     std::vector<MappedLandmark>* ekf,
                     std::vector<MappedLandmark>* graph) {
  const auto& landmarks = slam.frontend().landmarks();
  for (std::size_t i = 0; i < landmarks.size(); ++i) {
    const auto& l = landmarks[i];
    if (l.confirmed) {
      ekf->push_back({slam.frontend().ekf().landmark(static_cast<int>(i)), l.true_id});
    }
  }
  for (const auto& [id, p] : slam.GraphLandmarks()) {
    auto t = graph_identity.find(id);
    graph->push_back({p, t != graph_identity.end() ? t->second : -1});
  }
}

nlohmann::json StatsJson(const std::optional<AteStats>& stats) {
  return stats ? nlohmann::json::parse(stats->ToJson()) : nlohmann::json();
}

nlohmann::json RmseJson(const std::optional<AteStats>& stats) {
  return stats ? nlohmann::json(stats->rmse) : nlohmann::json();
}

}  // namespace

OnlineRunEvaluation EvaluateOnlineRun(const OnlineSlam& slam, const SensorLog& log) {
  OnlineRunEvaluation e;
  e.ekf = EvaluateRun(slam.frontend(), log);
  const std::vector<TimedPosition> graph = Positions(slam.GraphTrajectory());
  Alignment graph_alignment, ekf_alignment;
  e.graph_ate = AteAgainstLog(graph, log, &e.ate_reference, &graph_alignment);
  std::set<double> graph_times;
  for (const auto& p : graph) graph_times.insert(p.time_s);
  e.ekf_ate = AteAgainstLog(
      AtTimes(EkfPositions(slam.frontend()), graph_times), log, nullptr, &ekf_alignment);
  e.odometry_ate = AteAgainstLog(AtTimes(Positions(slam.DeadReckoning()), graph_times), log);
  e.trajectory_aligned = e.ekf_ate.has_value() && e.graph_ate.has_value();
  const std::vector<AssignedObservation> graph_observations = GraphObservations(slam);
  e.graph_association = ScoreAssociation(graph_observations);
  e.ekf_association = ScoreAssociation(FrontEndAssignments(slam.frontend()));
  std::vector<MappedLandmark> ekf_landmarks, graph_landmarks;
  MappedLandmarks(slam, LandmarkIdentities(graph_observations), &ekf_landmarks, &graph_landmarks);
  e.ekf_map = EvaluateMap(ekf_landmarks, log, e.trajectory_aligned ? &ekf_alignment : nullptr);
  e.graph_map =
      EvaluateMap(graph_landmarks, log, e.trajectory_aligned ? &graph_alignment : nullptr);
  return e;
}

std::string OnlineRunEvaluation::ToJson() const {
  nlohmann::json j;
  j["ate_reference"] = ate_reference;
  j["map_alignment"] = trajectory_aligned ? "trajectory" : "landmarks";
  j["graph"] = nlohmann::json::parse(graph_map.ToJson());
  j["graph"]["ate_rmse"] = RmseJson(graph_ate);
  j["graph"]["ate"] = StatsJson(graph_ate);
  const auto score = [](const std::optional<AssociationScore>& a, nlohmann::json* out) {
    (*out)["association"] = a ? nlohmann::json::parse(a->ToJson()) : nlohmann::json();
    (*out)["precision"] = a && a->assigned > 0 ? nlohmann::json(a->precision) : nlohmann::json();
    (*out)["recall"] = a && a->of_true > 0 ? nlohmann::json(a->recall) : nlohmann::json();
  };
  score(graph_association, &j["graph"]);
  j["ekf"] = nlohmann::json::parse(ekf_map.ToJson());
  score(ekf_association, &j["ekf"]);
  j["ekf"]["ate_rmse"] = RmseJson(ekf_ate);
  j["ekf"]["ate"] = StatsJson(ekf_ate);
  j["ekf"]["ate_all_poses"] = StatsJson(ekf.ate);
  j["odometry"] = {{"ate_rmse", RmseJson(odometry_ate)}, {"ate", StatsJson(odometry_ate)}};
  return j.dump(2);
}

}  // namespace fullslam
