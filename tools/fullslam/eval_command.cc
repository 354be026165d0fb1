// fullslam eval EST GT: ATE and RPE of a trajectory against a reference.
#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fullslam/cli.h"
#include "fullslam/commands.h"
#include "fullslam/eval/metrics.h"
#include "fullslam/eval/trajectory_file.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"

namespace fullslam::tools {
namespace {

struct EvalArgs {
  std::string estimate, truth, align = "auto", json;
  int rpe_delta = 1;
  double max_dt = 0.01;
  bool quiet = false;
};

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// TUM files, or g2o graphs whose pose vertices become a trajectory with
// time = vertex id.
Result<std::vector<TimedPose>> ReadTrajectory(const std::string& path) {
  if (!EndsWith(path, ".g2o")) return ReadTumFile(path);
  auto doc = ReadGraphFile(path);
  if (!doc.ok()) return doc.status();
  std::vector<TimedPose> poses;
  for (const auto& v : doc->graph.variables()) {
    if (!IsPose(v.type) || !v.has_estimate) continue;
    TimedPose p;
    p.time_s = static_cast<double>(v.id);
    if (v.type == VariableType::kPose2) {
      p.translation = Eigen::Vector3d(v.value[0], v.value[1], 0);
      p.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(v.value[2], Eigen::Vector3d::UnitZ()));
    } else {
      const Pose3 pose = v.AsPose3();
      p.translation = pose.translation();
      p.rotation = pose.rotation();
    }
    poses.push_back(p);
  }
  std::sort(poses.begin(), poses.end(), [](const TimedPose& a, const TimedPose& b) {
    return a.time_s < b.time_s;
  });
  if (poses.empty()) return Status::InvalidArgument(path + ": no pose vertices with values");
  return poses;
}

bool Planar(const std::vector<TimedPose>& poses) {
  return std::all_of(poses.begin(), poses.end(), [](const TimedPose& x) {
    return x.translation.z() == 0 && x.rotation.x() == 0 && x.rotation.y() == 0;
  });
}

std::vector<TimedPosition> Positions(const std::vector<TimedPose>& poses) {
  std::vector<TimedPosition> out;
  out.reserve(poses.size());
  for (const auto& x : poses) out.push_back({x.time_s, x.translation});
  return out;
}

nlohmann::json StatsJson(const ErrorStats& s) {
  return nlohmann::json{
      {"count", s.count}, {"rmse", s.rmse}, {"mean", s.mean}, {"median", s.median}, {"max", s.max}};
}

int RunEval(const EvalArgs& args) {
  const Console console("eval", args.quiet);
  Result<AlignMode> mode = AlignMode::kSe2;
  if (args.align != "auto") {
    mode = AlignModeFromString(args.align);
    if (!mode.ok()) return console.UsageError(mode.status().message() + " (or auto)");
  }
  AtomicFile json_file;
  if (!args.json.empty()) {
    if (Status s = json_file.Open(args.json); !s.ok()) return console.Error(s);
  }
  auto est = ReadTrajectory(args.estimate);
  if (!est.ok()) return console.Error(est.status());
  auto gt = ReadTrajectory(args.truth);
  if (!gt.ok()) return console.Error(gt.status());
  // auto: se3 where either trajectory leaves the plane (a z or a roll/pitch).
  if (args.align == "auto" && !(Planar(*est) && Planar(*gt))) mode = AlignMode::kSe3;
  Alignment alignment;
  auto ate =
      AbsoluteTrajectoryError(Positions(*est), Positions(*gt), *mode, args.max_dt, &alignment);
  if (!ate.ok()) return console.Error(ate.status());
  auto rpe = RelativePoseError(*est, *gt, args.rpe_delta, args.max_dt);
  console.Result(
      "%-10s %8s %12s %12s %12s %12s", "metric", "count", "rmse", "mean", "median", "max");
  auto row = [&console](const char* name, const ErrorStats& s) {
    console.Result(
        "%-10s %8zu %12.6g %12.6g %12.6g %12.6g", name, s.count, s.rmse, s.mean, s.median, s.max);
  };
  row("ATE [m]", *ate);
  if (rpe.ok()) {
    row("RPE [m]", rpe->translation);
    row("RPE [rad]", rpe->rotation);
  } else {
    console.Note("RPE: " + rpe.status().message());
  }
  console.Result("alignment %s, scale %.6g", ToString(*mode), alignment.scale);
  if (args.json.empty()) return kExitOk;
  nlohmann::json j;
  j["estimate"] = args.estimate;
  j["truth"] = args.truth;
  j["align"] = ToString(*mode);
  j["scale"] = alignment.scale;
  j["ate"] = StatsJson(*ate);
  j["ate_rmse"] = ate->rmse;
  if (rpe.ok()) {
    j["rpe_delta"] = args.rpe_delta;
    j["rpe_translation"] = StatsJson(rpe->translation);
    j["rpe_rotation"] = StatsJson(rpe->rotation);
  }
  WriteJson(j, json_file.stream());
  if (Status s = json_file.Commit(); !s.ok()) return console.Error(s);
  return kExitOk;
}

}  // namespace

void AddEvalCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<EvalArgs>();
  CLI::App* cmd = app->add_subcommand("eval", "ATE and RPE of a trajectory against a reference");
  cmd->add_option("estimate", args->estimate, "Estimated trajectory (TUM, or .g2o)")->required();
  cmd->add_option("truth", args->truth, "Reference trajectory (TUM, or .g2o)")->required();
  cmd->add_option("--align",
                  args->align,
                  "Alignment before the ATE (auto: se3 where a trajectory leaves the plane, "
                  "else se2)")
      ->check(OneOf({"auto", "se2", "se3", "sim3", "none"}))
      ->capture_default_str();
  cmd->add_option("--json", args->json, "Write the figures as JSON here");
  cmd->add_option("--rpe-delta", args->rpe_delta, "RPE over this many frames")
      ->check(AtLeast(1))
      ->capture_default_str();
  cmd->add_option("--max-dt", args->max_dt, "Largest time difference when pairing poses [s]")
      ->check(AtLeast(0))
      ->capture_default_str();
  AddQuietFlag(cmd, &args->quiet);
  cmd->callback([run, args] { *run = [args] { return RunEval(*args); }; });
}

}  // namespace fullslam::tools
