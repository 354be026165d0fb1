#include "fullslam/io/log_graph.h"

#include <cmath>
#include <unordered_map>

#include <Eigen/LU>

namespace fullslam {

Result<LogGraph> GraphFromLog(const SensorLog& log) {
  LogGraph out;
  Graph& graph = out.graph;
  // Landmark ids above every pose id: a power of ten beyond the pose count.
  Key offset = 10;
  while (offset <= static_cast<Key>(log.NumMotions()) + 1) offset *= 10;
  out.landmark_id_offset = offset;

  Pose2 pose = log.start.value_or(Pose2());
  Key pose_id = 0;
  Variable first = Variable::FromPose2(0, pose);
  first.fixed = true;
  (void)graph.AddVariable(first);
  std::vector<std::pair<double, Pose2>> truth;
  for (const auto& r : log.records) {
    if (const auto* t = std::get_if<TruthRecord>(&r)) truth.emplace_back(t->time_s, t->pose);
  }
  std::size_t truth_index = 0;
  auto truth_at = [&](double time) {
    while (truth_index < truth.size() && truth[truth_index].first < time - 1e-9) ++truth_index;
    if (truth_index < truth.size() && std::abs(truth[truth_index].first - time) < 1e-9) {
      return truth[truth_index].second;
    }
    return Pose2(std::nan(""), std::nan(""), 0);
  };
  out.true_poses.push_back(truth_at(log.start_time_s.value_or(0.0)));
  std::unordered_map<Key, bool> landmark_seen;
  for (const auto& r : log.records) {
    Pose2 increment;
    Eigen::Matrix3d covariance;
    double time = 0;
    if (const auto* o = std::get_if<OdometryRecord>(&r)) {
      increment = o->increment;
      covariance = o->covariance;
      time = o->time_s;
    } else if (const auto* v = std::get_if<VelocityRecord>(&r)) {
      Eigen::Matrix<double, 3, 2> J;
      increment = UnicycleIncrement(v->v, v->omega, v->dt_s, &J);
      covariance = J * Eigen::Vector2d(v->var_v, v->var_omega).asDiagonal() * J.transpose();
      time = v->time_s;
    } else if (const auto* scan = std::get_if<ScanRecord>(&r)) {
      for (std::size_t i = 0; i < scan->observations.size(); ++i) {
        const Observation& obs = scan->observations[i];
        if (obs.true_id < 0) continue;
        const double c = std::cos(obs.bearing_rad), s = std::sin(obs.bearing_rad);
        const Eigen::Vector2d z(obs.range * c, obs.range * s);
        Eigen::Matrix2d J;
        J << c, -obs.range * s, s, obs.range * c;
        Eigen::Matrix2d cov = J * scan->Covariance(i) * J.transpose();
        cov += 1e-12 * Eigen::Matrix2d::Identity();  // A landmark at range 0 has no bearing.
        const Key landmark = offset + obs.true_id;
        if (!landmark_seen[landmark]) {
          landmark_seen[landmark] = true;
          (void)graph.AddVariable(Variable::FromPoint2(landmark, pose.TransformFrom(z)));
        }
        graph.AddFactor(Factor::PosePoint2(pose_id, landmark, z, cov.inverse()));
      }
      continue;
    } else {
      continue;
    }
    // Variances so small the information overflows make no sense: floor them.
    covariance += 1e-12 * Eigen::Matrix3d::Identity();
    pose = pose * increment;
    ++pose_id;
    (void)graph.AddVariable(Variable::FromPose2(pose_id, pose));
    graph.AddFactor(Factor::BetweenPose2(pose_id - 1, pose_id, increment, covariance.inverse()));
    out.true_poses.push_back(truth_at(time));
  }
  return out;
}

}  // namespace fullslam
