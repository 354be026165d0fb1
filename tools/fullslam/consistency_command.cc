// fullslam consistency --world W --runs M --seed S -o OUTDIR: Monte Carlo
// NEES of the EKF and of the graph (its marginal covariances) on simulated
// runs. Run r uses seed S + r (each run its own world, route and noise); at
// every periodic solve the newest pose's error against the truth is
// weighed by the EKF's covariance and by the graph's marginal, and at the
// end every landmark's by both. Averages over runs are compared with their
// two-sided 95% chi-square bounds (eval/metrics.h).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <Eigen/Cholesky>
#include <nlohmann/json.hpp>

#include "fullslam/commands.h"
#include "fullslam/interrupt.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/run_outputs.h"
#include "fullslam/sim/simulator.h"
#include "fullslam/slam/online_slam.h"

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

double Nees(const Eigen::VectorXd& e, const Eigen::MatrixXd& covariance) {
  return e.dot(covariance.ldlt().solve(e));
}

nlohmann::json SummaryJson(const MonteCarloSummary& s, int dof) {
  return {{"dof", dof},
          {"average", s.average},
          {"runs", s.runs},
          {"lower", s.lower},
          {"upper", s.upper},
          {"fraction_inside", s.fraction_inside},
          {"overall_average", s.overall_average}};
}

int RunConsistency(const ConsistencyArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  InstallInterruptHandler();
  auto world = WorldTypeFromString(args.world);
  if (!world.ok()) return Fail(world.status().message());
  auto method = AssociationMethodFromString(args.association);
  if (!method.ok()) return Fail(method.status().message());
  if (args.runs < 1) return Fail("--runs must be >= 1");
  OutputFolder out;
  if (Status s = out.Create(args.output_dir); !s.ok()) return Fail(s.message());
  auto json_file = out.Open("consistency.json");
  auto csv_file = out.Open("nees.csv");
  if (!json_file.ok()) return Fail(json_file.status().message());
  if (!csv_file.ok()) return Fail(csv_file.status().message());

  std::vector<std::vector<double>> ekf_series, graph_series;
  std::vector<double> step_times;
  double ekf_landmark_sum = 0, graph_landmark_sum = 0;
  std::size_t landmark_count = 0;
  for (int r = 0; r < args.runs; ++r) {
    Simulator::Options sim;
    sim.world = *world;
    sim.steps = args.steps;
    sim.seed = args.seed + static_cast<std::uint64_t>(r);
    auto log = Simulator(sim).Run();
    if (!log.ok()) return Fail(log.status().message());
    OnlineSlam::Options options;
    options.frontend.association = *method;
    options.solve_every = args.solve_every;
    options.marginals = true;
    options.solver.callback = [](const Optimizer::IterationReport&) { return !Interrupted(); };
    OnlineSlam slam(*log, options);
    if (Status s = slam.Run(*log); !s.ok()) {
      if (Interrupted()) return Fail("interrupted; no output written");
      return Fail("run " + std::to_string(r) + ": " + s.message());
    }
    // The truth and the EKF's estimate at each pose's time.
    std::map<double, Pose2> truth;
    for (const auto& rec : log->records) {
      if (const auto* t = std::get_if<TruthRecord>(&rec)) truth[t->time_s] = t->pose;
    }
    std::map<double, const EkfFrontEnd::PoseEstimate*> ekf_at;
    for (const auto& e : slam.frontend().trajectory()) ekf_at[e.time_s] = &e;
    const std::vector<TimedPose> graph_poses = slam.GraphTrajectory();
    std::vector<double> ekf_nees, graph_nees;
    for (const auto& s : slam.solves()) {
      if (!s.newest_covariance) continue;
      const double t = graph_poses[static_cast<std::size_t>(s.newest_pose)].time_s;
      auto gt = truth.find(t);
      auto ekf = ekf_at.find(t);
      if (gt == truth.end() || ekf == ekf_at.end()) continue;
      graph_nees.push_back(Nees(s.newest_estimate.Minus(gt->second), *s.newest_covariance));
      ekf_nees.push_back(Nees(ekf->second->pose.Minus(gt->second), ekf->second->covariance));
      if (r == 0) step_times.push_back(t);
    }
    ekf_series.push_back(std::move(ekf_nees));
    graph_series.push_back(std::move(graph_nees));
    // Landmarks at the end: EKF covariance and graph marginal.
    const auto graph_landmarks = slam.GraphLandmarks();
    std::vector<Key> keys;
    std::vector<int> ids;
    for (const auto& [id, p] : graph_landmarks) {
      keys.push_back(slam.landmark_id_offset() + id);
      ids.push_back(id);
    }
    auto marginals = slam.mutable_mapper().Marginals(keys);
    if (!marginals.ok())
      return Fail("run " + std::to_string(r) + ": " + marginals.status().message());
    const auto& landmarks = slam.frontend().landmarks();
    for (std::size_t k = 0; k < ids.size(); ++k) {
      int index = -1;
      for (std::size_t i = 0; i < landmarks.size(); ++i) {
        if (landmarks[i].id == ids[k]) index = static_cast<int>(i);
      }
      if (index < 0) continue;
      auto truth_landmark = log->landmarks.find(landmarks[static_cast<std::size_t>(index)].true_id);
      if (truth_landmark == log->landmarks.end()) continue;
      graph_landmark_sum +=
          Nees(graph_landmarks.at(ids[k]) - truth_landmark->second, marginals.value()[k]);
      ekf_landmark_sum += Nees(slam.frontend().ekf().landmark(index) - truth_landmark->second,
                               slam.frontend().ekf().landmark_covariance(index));
      ++landmark_count;
    }
    if (!args.quiet) {
      std::fprintf(stderr, "fullslam consistency: run %d/%d done\n", r + 1, args.runs);
    }
  }
  const MonteCarloSummary ekf = SummarizeMonteCarlo(ekf_series, 3);
  const MonteCarloSummary graph = SummarizeMonteCarlo(graph_series, 3);
  const auto landmark_bounds = ChiSquareBounds(2, static_cast<int>(landmark_count), 0.95);
  const double n = landmark_count > 0 ? static_cast<double>(landmark_count) : 1.0;

  nlohmann::json j;
  j["world"] = args.world;
  j["runs"] = args.runs;
  j["seed"] = args.seed;
  j["steps"] = args.steps;
  j["solve_every"] = args.solve_every;
  j["association"] = args.association;
  j["probability"] = 0.95;
  j["step_times_s"] = step_times;
  j["pose_nees"] = {{"ekf", SummaryJson(ekf, 3)}, {"graph", SummaryJson(graph, 3)}};
  j["landmark_nees"] = {{"count", landmark_count},
                        {"ekf", ekf_landmark_sum / n},
                        {"graph", graph_landmark_sum / n},
                        {"lower", landmark_bounds.first},
                        {"upper", landmark_bounds.second}};
  j["time_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  *json_file.value() << j.dump(2) << '\n';
  std::ostream& csv = *csv_file.value();
  csv << "time_s,ekf_nees,graph_nees,lower,upper\n";
  for (std::size_t k = 0; k < ekf.average.size() && k < graph.average.size(); ++k) {
    csv << FormatDouble(k < step_times.size() ? step_times[k] : 0.0) << ','
        << FormatDouble(ekf.average[k]) << ',' << FormatDouble(graph.average[k]) << ','
        << FormatDouble(ekf.lower) << ',' << FormatDouble(ekf.upper) << '\n';
  }
  if (Status s = out.Commit(); !s.ok()) return Fail(s.message());
  std::printf(
      "consistency (%s, %d runs, %d steps, solve every %d): average pose NEES (3 dof, 95%% "
      "bounds [%.3f, %.3f]): EKF %.3f (%.0f%% of steps inside), graph %.3f (%.0f%% inside); "
      "landmark NEES (2 dof, %zu landmarks, bounds [%.3f, %.3f]): EKF %.3f, graph %.3f -> %s\n",
      args.world.c_str(),
      args.runs,
      args.steps,
      args.solve_every,
      ekf.lower,
      ekf.upper,
      ekf.overall_average,
      100 * ekf.fraction_inside,
      graph.overall_average,
      100 * graph.fraction_inside,
      landmark_count,
      landmark_bounds.first,
      landmark_bounds.second,
      ekf_landmark_sum / n,
      graph_landmark_sum / n,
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
