// fullslam eval EST GT: ATE and RPE of a trajectory against a reference.
#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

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

int RunEval(const EvalArgs& args) {
  auto fail = [](const std::string& m) {
    std::fprintf(stderr, "fullslam eval: error: %s\n", m.c_str());
    return 1;
  };
  Result<AlignMode> mode = AlignMode::kSe2;
  if (args.align != "auto") {
    mode = AlignModeFromString(args.align);
    if (!mode.ok()) return fail(mode.status().message() + " (or auto)");
  }
  AtomicFile json_file;
  if (!args.json.empty()) {
    if (Status s = json_file.Open(args.json); !s.ok()) return fail(s.message());
  }
  auto est = ReadTrajectory(args.estimate);
  if (!est.ok()) return fail(est.status().message());
  auto gt = ReadTrajectory(args.truth);
  if (!gt.ok()) return fail(gt.status().message());
  // auto: se3 where either trajectory leaves the plane (a z or a roll/pitch).
  auto planar = [](const std::vector<TimedPose>& p) {
    return std::all_of(p.begin(), p.end(), [](const TimedPose& x) {
      return x.translation.z() == 0 && x.rotation.x() == 0 && x.rotation.y() == 0;
    });
  };
  if (args.align == "auto" && !(planar(*est) && planar(*gt))) mode = AlignMode::kSe3;
  auto positions = [](const std::vector<TimedPose>& p) {
    std::vector<TimedPosition> out;
    out.reserve(p.size());
    for (const auto& x : p) out.push_back({x.time_s, x.translation});
    return out;
  };
  Alignment alignment;
  auto ate =
      AbsoluteTrajectoryError(positions(*est), positions(*gt), *mode, args.max_dt, &alignment);
  if (!ate.ok()) return fail(ate.status().message());
  auto rpe = RelativePoseError(*est, *gt, args.rpe_delta, args.max_dt);
  std::printf(
      "%-10s %8s %12s %12s %12s %12s\n", "metric", "count", "rmse", "mean", "median", "max");
  auto row = [](const char* name, const ErrorStats& s) {
    std::printf(
        "%-10s %8zu %12.6g %12.6g %12.6g %12.6g\n", name, s.count, s.rmse, s.mean, s.median, s.max);
  };
  row("ATE [m]", *ate);
  if (rpe.ok()) {
    row("RPE [m]", rpe->translation);
    row("RPE [rad]", rpe->rotation);
  } else {
    std::printf("RPE: %s\n", rpe.status().message().c_str());
  }
  std::printf("alignment %s, scale %.6g\n", ToString(*mode), alignment.scale);
  if (!args.json.empty()) {
    auto stats = [](const ErrorStats& s) {
      return nlohmann::json{{"count", s.count},
                            {"rmse", s.rmse},
                            {"mean", s.mean},
                            {"median", s.median},
                            {"max", s.max}};
    };
    nlohmann::json j;
    j["estimate"] = args.estimate;
    j["truth"] = args.truth;
    j["align"] = ToString(*mode);
    j["scale"] = alignment.scale;
    j["ate"] = stats(*ate);
    j["ate_rmse"] = ate->rmse;
    if (rpe.ok()) {
      j["rpe_delta"] = args.rpe_delta;
      j["rpe_translation"] = stats(rpe->translation);
      j["rpe_rotation"] = stats(rpe->rotation);
    }
    json_file.stream() << j.dump(2) << '\n';
    if (Status s = json_file.Commit(); !s.ok()) return fail(s.message());
  }
  return 0;
}

}  // namespace

void AddEvalCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<EvalArgs>();
  CLI::App* cmd = app->add_subcommand("eval", "ATE and RPE of a trajectory against a reference");
  cmd->add_option("estimate", args->estimate, "Estimated trajectory (TUM, or .g2o)")->required();
  cmd->add_option("truth", args->truth, "Reference trajectory (TUM, or .g2o)")->required();
  cmd->add_option(
      "--align",
      args->align,
      "auto (default: se3 where a trajectory leaves the plane, else se2), se2, se3, sim3 or none");
  cmd->add_option("--json", args->json, "Write the figures as JSON here");
  cmd->add_option("--rpe-delta", args->rpe_delta, "RPE over this many frames")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--max-dt", args->max_dt, "Largest time difference when pairing poses [s]");
  cmd->callback([run, args] { *run = [args] { return RunEval(*args); }; });
}

}  // namespace fullslam::tools
