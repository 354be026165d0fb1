// fullslam consistency --world W --runs M --seed S -o OUTDIR: Monte Carlo
// NEES of the EKF and of the graph (its marginal covariances) on simulated
// runs, run r with seed S + r (slam/consistency.h); writes consistency.json
// and nees.csv.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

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
  bool quiet = false;
};

int Fail(const std::string& message) {
  std::fprintf(stderr, "fullslam consistency: error: %s\n", message.c_str());
  return 1;
}

int RunConsistency(const ConsistencyArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  InstallInterruptHandler();
  CampaignOptions options;
  auto world = WorldTypeFromString(args.world);
  if (!world.ok()) return Fail(world.status().message());
  options.world = *world;
  auto method = AssociationMethodFromString(args.association);
  if (!method.ok()) return Fail(method.status().message());
  options.association = *method;
  options.runs = args.runs;
  options.seed = args.seed;
  options.steps = args.steps;
  options.solve_every = args.solve_every;
  options.keep_going = [] { return !Interrupted(); };
  if (!args.quiet) {
    options.progress = [](int done, int runs) {
      std::fprintf(stderr, "fullslam consistency: run %d/%d done\n", done, runs);
    };
  }
  if (Status s = options.Validate(); !s.ok()) return Fail(s.message());
  OutputFolder out;
  if (Status s = out.Create(args.output_dir); !s.ok()) return Fail(s.message());
  auto json_file = out.Open("consistency.json");
  auto csv_file = out.Open("nees.csv");
  if (!json_file.ok()) return Fail(json_file.status().message());
  if (!csv_file.ok()) return Fail(csv_file.status().message());

  auto campaign = RunConsistencyCampaign(options);
  if (!campaign.ok()) {
    if (Interrupted()) return Fail("interrupted; no output written");
    return Fail(campaign.status().message());
  }
  const ConsistencyCampaign& c = *campaign;
  nlohmann::json j = nlohmann::json::parse(c.ToJson());
  j["time_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  *json_file.value() << j.dump(2) << '\n';
  c.WriteCsv(*csv_file.value());
  if (Status s = out.Commit(); !s.ok()) return Fail(s.message());
  std::printf(
      "consistency (%s, %d runs, %d steps, solve every %d): average pose NEES (3 dof, 95%% "
      "bounds [%.3f, %.3f]): EKF %.3f (%.0f%% of steps inside), graph %.3f (%.0f%% inside); "
      "landmark NEES (2 dof, %zu landmarks, bounds [%.3f, %.3f]): EKF %.3f, graph %.3f -> %s\n",
      args.world.c_str(),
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
  return 0;
}

}  // namespace

void AddConsistencyCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<ConsistencyArgs>();
  CLI::App* cmd = app->add_subcommand(
      "consistency", "Monte Carlo NEES of the EKF and the graph on simulated runs");
  cmd->add_option("--world", args->world, "uniform (default), manhattan or victoria");
  cmd->add_option("--runs", args->runs, "Monte Carlo runs (default 20)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--seed", args->seed, "Seed of the first run (run r uses seed + r)");
  cmd->add_option("--steps", args->steps, "Steps per run (default 300)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--solve-every", args->solve_every, "Graph solve (and NEES sample) every K steps")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--association", args->association, "known (default), nn or jcbb");
  cmd->add_option("-o,--output", args->output_dir, "Output folder")->required();
  cmd->add_flag("-q,--quiet", args->quiet, "No progress lines");
  cmd->callback([run, args] { *run = [args] { return RunConsistency(*args); }; });
}

}  // namespace fullslam::tools
