// fullslam consistency --world W --runs M --seed S -o OUTDIR: Monte Carlo
// NEES of the EKF and of the graph (its marginal covariances) on simulated
// runs, run r with seed S + r (slam/consistency.h); writes consistency.json
// and nees.csv; with --estimators ekf,ukf,eif,seif,fastslam2,graph every
// listed online estimator is scored beside the graph on the same runs
// (estimators.csv: the average pose NEES over time per estimator, and a table
// line per estimator). A run that fails is recorded and left out; the command
// fails (exit 1, nothing written) only when no run succeeded.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fullslam/cli.h"
#include "fullslam/commands.h"
#include "fullslam/interrupt.h"
#include "fullslam/run_outputs.h"
#include "fullslam/slam/consistency.h"

namespace fullslam::tools {
namespace {

struct ConsistencyArgs {
  std::string world = "uniform";
  int runs = 20;
  std::uint64_t seed = 1;
  int steps = 300;
  int solve_every = 10;
  std::string association = "known";
  std::string output_dir;
  std::string estimators;  // Comma-separated; empty: the EKF and the graph only.
  int particles = 100;
  int seif_active = 12;
  bool seif_exact = false;
  bool quiet = false;
};

// "ekf,ukf,graph" → the filters (the graph always runs: it is the reference).
Result<std::vector<EstimatorKind>> ParseEstimators(const std::string& list) {
  std::vector<EstimatorKind> kinds;
  std::size_t begin = 0;
  while (begin <= list.size() && !list.empty()) {
    const std::size_t end = std::min(list.find(',', begin), list.size());
    const std::string name = list.substr(begin, end - begin);
    if (name != "graph") {
      auto kind = EstimatorKindFromString(name);
      if (!kind.ok()) {
        return Status::InvalidArgument("--estimators: unknown estimator '" + name +
                                       "'; expected a comma-separated list of " + EstimatorNames() +
                                       ", graph");
      }
      kinds.push_back(*kind);
    }
    begin = end + 1;
  }
  return kinds;
}

int RunConsistency(const ConsistencyArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  const Console console("consistency", args.quiet);
  EnableGracefulStop();
  CampaignOptions options;
  auto world = WorldTypeFromString(args.world);
  if (!world.ok()) return console.UsageError(world.status());
  options.world = *world;
  auto method = AssociationMethodFromString(args.association);
  if (!method.ok()) return console.UsageError(method.status());
  options.association = *method;
  options.runs = args.runs;
  options.seed = args.seed;
  options.steps = args.steps;
  options.solve_every = args.solve_every;
  auto filters = ParseEstimators(args.estimators);
  if (!filters.ok()) return console.UsageError(filters.status());
  options.filters = *filters;
  options.filter_options.fastslam2.particles = args.particles;
  options.filter_options.seif.max_active_landmarks = args.seif_active;
  options.filter_options.seif.exact_recovery = args.seif_exact;
  options.keep_going = [] { return !Interrupted(); };
  options.progress = [&console](int done, int runs) {
    console.Progress("fullslam consistency: run %d/%d done", done, runs);
  };
  if (Status s = options.Validate(); !s.ok()) return console.UsageError(s);
  OutputFolder out;
  if (Status s = out.Create(args.output_dir); !s.ok()) return console.Error(s);
  auto json_file = out.Open("consistency.json");
  auto csv_file = out.Open("nees.csv");
  if (!json_file.ok()) return console.Error(json_file.status());
  if (!csv_file.ok()) return console.Error(csv_file.status());
  auto estimators_file = out.Open("estimators.csv");
  if (!estimators_file.ok()) return console.Error(estimators_file.status());

  auto campaign = RunConsistencyCampaign(options);
  if (!campaign.ok()) {
    if (Interrupted()) return console.Error("interrupted; no output written");
    return console.Error(campaign.status());
  }
  const ConsistencyCampaign& c = *campaign;
  nlohmann::json j = nlohmann::json::parse(c.ToJson());
  j["time_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  WriteJson(j, *json_file.value());
  c.WriteCsv(*csv_file.value());
  c.WriteEstimatorsCsv(*estimators_file.value());
  if (Status s = out.Commit(); !s.ok()) return console.Error(s);
  // A failed run is reported, not fatal: the figures are over the others.
  for (const auto& f : c.failed_runs) {
    console.Result("run %d (seed %llu) failed and is left out: %s",
                   f.run,
                   static_cast<unsigned long long>(f.seed),
                   f.reason.c_str());
  }
  console.Result(
      "consistency (%s, %d of %d runs succeeded, %d steps, solve every %d): average pose NEES (3 "
      "dof, 95%% "
      "bounds [%.3f, %.3f]): EKF %.3f (%.0f%% of steps inside), graph %.3f (%.0f%% inside); "
      "landmark NEES (2 dof, %zu landmarks, bounds [%.3f, %.3f]): EKF %.3f, graph %.3f -> %s",
      args.world.c_str(),
      c.succeeded_runs,
      args.runs,
      args.steps,
      args.solve_every,
      c.ekf_pose.lower,
      c.ekf_pose.upper,
      c.ekf_pose.overall_average,
      100 * c.ekf_pose.fraction_inside,
      c.graph_pose.overall_average,
      100 * c.graph_pose.fraction_inside,
      c.landmark_count,
      c.landmark_lower,
      c.landmark_upper,
      c.ekf_landmark_nees,
      c.graph_landmark_nees,
      args.output_dir.c_str());
  for (const auto& e : c.estimators) {
    console.Result(
        "  %-9s pose NEES %9.3f (%3.0f%% inside [%.3f, %.3f]); landmark NEES %9.3f (per-run "
        "band [%.3f, %.3f]); joint %8.3f/dof (bounds [%.3f, %.3f]); ATE %.3f m; map %.3f m; "
        "%.3f s/run",
        e.name.c_str(),
        e.pose.overall_average,
        100 * e.pose.fraction_inside,
        e.pose.lower,
        e.pose.upper,
        e.landmark_nees,
        e.run_average_lower,
        e.run_average_upper,
        e.joint_nees_per_dof,
        e.joint_lower,
        e.joint_upper,
        e.ate_rmse,
        e.map_rmse,
        e.time_s);
  }
  return kExitOk;
}

}  // namespace

void AddConsistencyCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<ConsistencyArgs>();
  CLI::App* cmd = app->add_subcommand(
      "consistency", "Monte Carlo NEES of the EKF and the graph on simulated runs");
  cmd->add_option("--world", args->world, "Simulated world")
      ->check(OneOf({"uniform", "manhattan", "victoria"}))
      ->capture_default_str();
  cmd->add_option("--runs", args->runs, "Monte Carlo runs")
      ->check(Integer(1, 1e7))
      ->capture_default_str();
  cmd->add_option("--seed", args->seed, "Seed of the first run (run r uses seed + r)")
      ->check(Integer(0, 1e18))
      ->capture_default_str();
  cmd->add_option("--steps", args->steps, "Steps per run")
      ->check(Integer(1, 1e8))
      ->capture_default_str();
  cmd->add_option("--solve-every", args->solve_every, "Graph solve (and NEES sample) every K steps")
      ->check(Integer(1, 1e9))
      ->capture_default_str();
  cmd->add_option("--association", args->association, "Data association")
      ->check(OneOf({"known", "nn", "jcbb"}))
      ->capture_default_str();
  cmd->add_option(
      "--estimators",
      args->estimators,
      "Estimators to score beside the graph, comma-separated: " + EstimatorNames() + ", graph");
  cmd->add_option("--particles", args->particles, "FastSLAM 2.0 particles")
      ->check(Integer(1, 1000000))
      ->capture_default_str();
  cmd->add_option(
         "--seif-active", args->seif_active, "SEIF active landmarks (0: no sparsification)")
      ->check(Integer(0, 100000))
      ->capture_default_str();
  cmd->add_flag(
      "--seif-exact", args->seif_exact, "SEIF: exact (dense) mean and covariance recovery");
  cmd->add_option("-o,--output", args->output_dir, "Output folder")->required();
  AddQuietFlag(cmd, &args->quiet);
  cmd->callback([run, args] { *run = [args] { return RunConsistency(*args); }; });
}

}  // namespace fullslam::tools
