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
#include "fullslam/eval/trajectory_eval.h"
#include "fullslam/io/atomic_file.h"

namespace fullslam::tools {
namespace {

struct EvalArgs {
  std::string estimate, truth, align = "auto", json;
  int rpe_delta = 1;
  double max_dt = 0.01;
  bool quiet = false;
};

int RunEval(const EvalArgs& args) {
  const Console console("eval", args.quiet);
  Result<AlignMode> mode = AlignMode::kSe2;
  if (args.align != "auto") {
    mode = AlignModeFromString(args.align);
    if (!mode.ok()) return console.UsageError(mode.status().message() + " (or auto)");
  }
  AtomicFile json_file;
  if (Status s = OpenOutputs({{args.estimate, "the estimate"}, {args.truth, "the truth"}},
                             {{&json_file, args.json, "--json"}});
      !s.ok()) {
    return console.ErrorOrUsage(s);
  }
  auto est = ReadTrajectoryFile(args.estimate);
  if (!est.ok()) return console.Error(est.status());
  auto gt = ReadTrajectoryFile(args.truth);
  if (!gt.ok()) return console.Error(gt.status());
  TrajectoryEvalOptions options;
  if (args.align != "auto") options.align = *mode;
  options.rpe_delta = args.rpe_delta;
  options.max_dt_s = args.max_dt;
  auto evaluation = EvaluateTrajectory(*est, *gt, options);
  if (!evaluation.ok()) return console.Error(evaluation.status());
  const TrajectoryEvaluation& e = *evaluation;
  console.Result(
      "%-10s %8s %12s %12s %12s %12s", "metric", "count", "rmse", "mean", "median", "max");
  auto row = [&console](const char* name, const ErrorStats& s) {
    console.Result(
        "%-10s %8zu %12.6g %12.6g %12.6g %12.6g", name, s.count, s.rmse, s.mean, s.median, s.max);
  };
  row("ATE [m]", e.ate);
  if (e.rpe) {
    row("RPE [m]", e.rpe->translation);
    row("RPE [rad]", e.rpe->rotation);
  } else {
    console.Note("RPE: " + e.rpe_unavailable);
  }
  console.Result("alignment %s, scale %.6g", ToString(e.align), e.scale);
  if (args.json.empty()) return kExitOk;
  nlohmann::json j = nlohmann::json::parse(e.ToJson());
  j["estimate"] = args.estimate;
  j["truth"] = args.truth;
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
      ->check(Integer(1, 1e9))
      ->capture_default_str();
  cmd->add_option("--max-dt", args->max_dt, "Largest time difference when pairing poses [s]")
      ->check(AtLeast(0))
      ->capture_default_str();
  AddQuietFlag(cmd, &args->quiet);
  cmd->callback([run, args] { *run = [args] { return RunEval(*args); }; });
}

}  // namespace fullslam::tools
