#include "fullslam/eval/trajectory_eval.h"

#include <algorithm>

#include <nlohmann/json.hpp>

#include "fullslam/eval/trajectory_file.h"
#include "fullslam/io/graph_io.h"

namespace fullslam {
namespace {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::vector<TimedPosition> Positions(const std::vector<TimedPose>& poses) {
  std::vector<TimedPosition> out;
  out.reserve(poses.size());
  for (const auto& x : poses) out.push_back({x.time_s, x.translation});
  return out;
}

}  // namespace

Result<std::vector<TimedPose>> ReadTrajectoryFile(const std::string& path) {
  if (!EndsWith(path, ".g2o")) return ReadTumFile(path);
  auto doc = ReadGraphFile(path);
  if (!doc.ok()) return doc.status();
  std::vector<TimedPose> poses;
  for (const auto& v : doc->graph.variables()) {
    if (!IsPose(v.type) || !v.has_estimate) continue;
    const auto time = static_cast<double>(v.id);
    if (v.type == VariableType::kPose2) {
      poses.push_back(TimedPose2d(time, v.value[0], v.value[1], v.value[2]));
    } else {
      const Pose3 pose = v.AsPose3();
      poses.push_back({time, pose.rotation(), pose.translation()});
    }
  }
  std::sort(poses.begin(), poses.end(), [](const TimedPose& a, const TimedPose& b) {
    return a.time_s < b.time_s;
  });
  if (poses.empty()) return Status::InvalidArgument(path + ": no pose vertices with values");
  return poses;
}

bool IsPlanar(const std::vector<TimedPose>& poses) {
  return std::all_of(poses.begin(), poses.end(), [](const TimedPose& x) {
    return x.translation.z() == 0 && x.rotation.x() == 0 && x.rotation.y() == 0;
  });
}

bool IsPositionReference(const std::vector<TimedPose>& poses) {
  return !poses.empty() && std::all_of(poses.begin(), poses.end(), [](const TimedPose& x) {
    return x.rotation.x() == 0 && x.rotation.y() == 0 && x.rotation.z() == 0;
  });
}

Result<TrajectoryEvaluation> EvaluateTrajectory(const std::vector<TimedPose>& estimate,
                                                const std::vector<TimedPose>& truth,
                                                const TrajectoryEvalOptions& options) {
  TrajectoryEvaluation out;
  out.align = options.align.value_or(IsPlanar(estimate) && IsPlanar(truth) ? AlignMode::kSe2
                                                                           : AlignMode::kSe3);
  out.position_reference = IsPositionReference(truth);
  AteOptions ate_options;
  ate_options.align = out.align;
  ate_options.pairing = options.pairing;
  if (options.reject_mad_k.has_value() || out.position_reference) {
    RejectionOptions rejection;
    rejection.k = options.reject_mad_k.value_or(rejection.k);
    if (!(rejection.k >= 0.0)) {
      return Status::InvalidArgument("blunder rejection: k must be >= 0 (0: off)");
    }
    if (rejection.k > 0.0) ate_options.rejection = rejection;
  }
  Alignment alignment;
  auto ate =
      AbsoluteTrajectoryError(Positions(estimate), Positions(truth), ate_options, &alignment);
  if (!ate.ok()) return ate.status();
  out.ate = std::move(ate).value();
  out.scale = alignment.scale;
  out.rpe_delta = options.rpe_delta;
  auto rpe = RelativePoseError(estimate, truth, options.rpe_delta, options.pairing);
  if (rpe.ok()) {
    out.rpe = *rpe;
  } else {
    out.rpe_unavailable = rpe.status().message();
  }
  return out;
}

std::string TrajectoryEvaluation::ToJson() const {
  nlohmann::json j;
  j["align"] = ToString(align);
  j["scale"] = scale;
  j["reference"] = position_reference ? "position" : "pose";
  j["ate"] = nlohmann::json::parse(ate.ToJson());
  j["ate_rmse"] = ate.rmse;
  if (rpe) {
    j["rpe_delta"] = rpe_delta;
    j["rpe_translation"] = nlohmann::json::parse(rpe->translation.ToJson());
    j["rpe_rotation"] = nlohmann::json::parse(rpe->rotation.ToJson());
  }
  return j.dump(2);
}

}  // namespace fullslam
