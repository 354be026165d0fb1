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
  double max_dt = PairingOptions().max_dt_s;
  double max_gap = PairingOptions().max_gap_s;
  double reject_mad = RejectionOptions().k;
  bool reject_mad_given = false;  // --reject-mad on the command line.
  bool quiet = false;
};

// The table of figures, the robust ATE's rule and the pairing, to stdout.
void PrintEvaluation(const Console& console, const TrajectoryEvaluation& e) {
  console.Result("%-10s %8s %12s %12s %12s %12s %12s",
                 "metric",
                 "count",
                 "rmse",
                 "mean",
                 "median",
                 "p90",
                 "max");
  auto row = [&console](const char* name, const ErrorStats& s) {
    console.Result("%-10s %8zu %12.6g %12.6g %12.6g %12.6g %12.6g",
                   name,
                   s.count,
                   s.rmse,
                   s.mean,
                   s.median,
                   s.p90,
                   s.max);
  };
  row("ATE [m]", e.ate);
  if (e.ate.robust) row("ATE robust", e.ate.robust->kept);
  if (e.rpe) {
    row("RPE [m]", e.rpe->translation);
    row("RPE [rad]", e.rpe->rotation);
  } else {
    console.Note("RPE: " + e.rpe_unavailable);
  }
  console.Result("paired %zu of %zu %s reference samples",
                 e.ate.count,
                 e.ate.count + e.ate.unpaired,
                 e.position_reference ? "position" : "pose");
  if (const auto& r = e.ate.robust) {
    console.Result("robust ATE: %zu rejected beyond %.6g m after %d refit(s)%s; rule: %s",
                   r->rejected,
                   r->threshold,
                   r->rounds,
                   r->converged ? "" : " (stopped before the kept set repeated)",
                   r->rule.c_str());
  }
  console.Result("alignment %s, scale %.6g", ToString(e.align), e.scale);
}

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
  options.pairing.max_dt_s = args.max_dt;
  options.pairing.max_gap_s = args.max_gap;
  if (args.reject_mad_given) options.reject_mad_k = args.reject_mad;
  auto evaluation = EvaluateTrajectory(*est, *gt, options);
  if (!evaluation.ok()) return console.Error(evaluation.status());
  const TrajectoryEvaluation& e = *evaluation;
  PrintEvaluation(console, e);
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
  cmd->add_option("--max-dt",
                  args->max_dt,
                  "Pair a reference sample with the nearest estimate sample within this [s]")
      ->check(AtLeast(0))
      ->capture_default_str();
  cmd->add_option("--max-gap",
                  args->max_gap,
                  "Else interpolate the estimate between samples at most this far apart [s] "
                  "(0: never)")
      ->check(AtLeast(0))
      ->capture_default_str();
  cmd->add_option("--reject-mad",
                  args->reject_mad,
                  "Robust ATE beside the plain one: reject errors beyond median + K * 1.4826 * "
                  "MAD and refit (0: off; by default on against a position-only reference)")
      ->check(AtLeast(0))
      ->capture_default_str()
      ->each([args](const std::string&) { args->reject_mad_given = true; });
  AddQuietFlag(cmd, &args->quiet);
  cmd->callback([run, args] { *run = [args] { return RunEval(*args); }; });
}

}  // namespace fullslam::tools
