// fullslam consistency --world W --runs M --seed S -o OUTDIR: Monte Carlo
// NEES of the EKF and of the graph (its marginal covariances) on simulated
// runs, run r with seed S + r (slam/consistency.h); writes consistency.json
// nees.csv and campaign.json (the runs merged as `fullslam campaign` merges
// its shards: the same bytes for the same seeds); with --estimators
// ekf,ukf,eif,seif,fastslam2,graph every listed online estimator is scored beside the graph on the
// same runs (estimators.csv: the average pose NEES over time per estimator, and a table line per
// estimator). A run that fails is recorded and left out; the command fails (exit 1, nothing
// written) only when no run succeeded.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fullslam/campaign/campaign.h"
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
  double noise = 1.0;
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

// The campaign spec of these flags: one cell, a shard per run.
Result<CampaignSpec> SpecOf(const ConsistencyArgs& args) {
  CampaignSpec spec;
  auto world = WorldTypeFromString(args.world);
  if (!world.ok()) return world.status();
  spec.worlds = {*world};
  auto method = AssociationMethodFromString(args.association);
  if (!method.ok()) return method.status();
  spec.association = *method;
  auto filters = ParseEstimators(args.estimators);
  if (!filters.ok()) return filters.status();
  if (!args.estimators.empty()) {
    for (EstimatorKind kind : *filters) spec.estimators.emplace_back(ToString(kind));
    if (args.estimators.find("graph") != std::string::npos) spec.estimators.emplace_back("graph");
  }
  spec.steps = {args.steps};
  spec.noise = {args.noise};
  spec.runs = args.runs;
  spec.seed = args.seed;
  spec.solve_every = args.solve_every;
  spec.particles = args.particles;
  spec.seif_active = args.seif_active;
  spec.seif_exact = args.seif_exact;
  auto options = CellOptions(spec, CampaignCells(spec).front());
  if (!options.ok()) return options.status();
  return spec;
}

// Every run in this process, in order, merged as a campaign's shards are.
Result<CampaignMerge> RunShards(const CampaignSpec& spec, const Console& console) {
  std::vector<std::optional<ShardRecord>> records;
  const std::vector<Shard> shards = CampaignShards(spec);
  for (const Shard& shard : shards) {
    auto record = RunShard(spec, shard, [] { return !Interrupted(); });
    if (!record.ok())
      return Status(record.status().code(),
                    "run " + std::to_string(shard.run) + ": " + record.status().message());
    records.emplace_back(std::move(*record));
    console.Progress("fullslam consistency: run %d/%zu done", shard.run + 1, shards.size());
  }
  return MergeCampaign(spec, records);
}

int RunConsistency(const ConsistencyArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  const Console console("consistency", args.quiet);
  EnableGracefulStop();
  auto spec = SpecOf(args);
  if (!spec.ok()) return console.UsageError(spec.status());
  OutputFolder out;
  if (Status s = out.Create(args.output_dir); !s.ok()) return console.Error(s);
  auto json_file = out.Open("consistency.json");
  auto csv_file = out.Open("nees.csv");
  if (!json_file.ok()) return console.Error(json_file.status());
  if (!csv_file.ok()) return console.Error(csv_file.status());
  auto estimators_file = out.Open("estimators.csv");
  if (!estimators_file.ok()) return console.Error(estimators_file.status());
  auto campaign_file = out.Open("campaign.json");
  if (!campaign_file.ok()) return console.Error(campaign_file.status());

  auto merge = RunShards(*spec, console);
  if (!merge.ok()) {
    if (Interrupted()) return console.Error("interrupted; no output written");
    return console.Error(merge.status());
  }
  if (!merge->cells.front()) {
    // Every run failed: the merge names the first failure.
    const ShardRecord& first = merge->records.front();
    return console.Error(Status::SolverFailure("every run failed; run 0 (seed " +
                                               std::to_string(first.shard.seed) +
                                               "): " + first.outcome.failure));
  }
  *campaign_file.value() << merge->json;
  const ConsistencyCampaign& c = *merge->cells.front();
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
  cmd->add_option("--noise", args->noise, "Every simulated noise sigma times this")
      ->check(Above(0.0))
      ->check(InRange(0.0, 1000.0))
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
