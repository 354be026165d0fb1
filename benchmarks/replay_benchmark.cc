// fullslam_replay_benchmark: incremental solving measured as a pipeline
// uses it. Each graph file is replayed into a Mapper pose by pose
// (backend/replay.h): Mapper::Update() after every pose, the newest pose
// read, one full Solve() at the end; beside it the batch solve of the same
// file (Optimizer from the file's values) and, with --every-pose-solve, a
// full Solve() after every pose. Prints one row per file: times (median of
// --repeat runs), the ratio to the batch solve, and the final χ² against
// the batch optimum.
//   fullslam_replay_benchmark [--window N] [--probability P] [--full-every N]
//                             [--every-pose-solve] [--repeat R] FILE...
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "fullslam/backend/initialization.h"
#include "fullslam/backend/optimizer.h"
#include "fullslam/backend/replay.h"
#include "fullslam/io/graph_io.h"

namespace {

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

struct Flags {
  fullslam::Mapper::Options mapper;
  bool every_pose_solve = false;
  int repeat = 3;
  std::vector<std::string> files;
};

bool Parse(int argc, char** argv, Flags* flags) {
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    const bool has_value = a + 1 < argc;
    if (arg == "--window" && has_value) {
      flags->mapper.incremental.window_poses = std::atoi(argv[++a]);
    } else if (arg == "--probability" && has_value) {
      flags->mapper.incremental.full_solve_probability = std::atof(argv[++a]);
    } else if (arg == "--full-every" && has_value) {
      flags->mapper.incremental.full_every_poses = std::atoi(argv[++a]);
    } else if (arg == "--repeat" && has_value) {
      flags->repeat = std::max(1, std::atoi(argv[++a]));
    } else if (arg == "--every-pose-solve") {
      flags->every_pose_solve = true;
    } else if (!arg.empty() && arg[0] == '-') {
      std::fprintf(stderr, "unknown or incomplete option %s\n", arg.c_str());
      return false;
    } else {
      flags->files.push_back(arg);
    }
  }
  if (fullslam::Status s = flags->mapper.Validate(); !s.ok()) {
    std::fprintf(stderr, "%s\n", s.message().c_str());
    return false;
  }
  return !flags->files.empty();
}

// How far the newest pose read after each step of `a` is from `b`'s:
// RMS and largest position difference.
void PrintNewestDifference(const fullslam::ReplaySummary& a, const fullslam::ReplaySummary& b) {
  double sum = 0.0, worst = 0.0;
  for (std::size_t t = 0; t < a.newest.size() && t < b.newest.size(); ++t) {
    const auto& u = a.newest[t].value;
    const auto& v = b.newest[t].value;
    const double d2 =
        (u[0] - v[0]) * (u[0] - v[0]) + (u[1] - v[1]) * (u[1] - v[1]) +
        (a.newest[t].type == fullslam::VariableType::kPose3 ? (u[2] - v[2]) * (u[2] - v[2]) : 0.0);
    sum += d2;
    worst = std::max(worst, std::sqrt(d2));
  }
  const double n = static_cast<double>(std::max<std::size_t>(1, a.newest.size()));
  std::printf("  newest pose after each update vs after each full solve: RMS %.4f m, max %.4f m\n",
              std::sqrt(sum / n),
              worst);
}

// One replay of `graph` in `step` mode, median time over the repeats.
bool ReplayRow(const fullslam::Graph& graph,
               const Flags& flags,
               fullslam::ReplayOptions::Step step,
               double batch_time,
               double batch_chi2,
               const char* label,
               fullslam::ReplaySummary* out) {
  std::vector<double> times;
  fullslam::ReplaySummary& last = *out;
  for (int r = 0; r < flags.repeat; ++r) {
    fullslam::ReplayOptions replay;
    replay.step = step;
    fullslam::Result<fullslam::ReplaySummary> summary = Replay(graph, flags.mapper, replay);
    if (!summary.ok()) {
      std::fprintf(stderr, "replay: %s\n", summary.status().message().c_str());
      return false;
    }
    times.push_back(summary->total_time_s);
    last = std::move(summary).value();
  }
  const double total = Median(times);
  const double chi2 = last.final_solve.final_chi2;
  std::printf(
      "  %-18s %9.3f s = %7.1fx batch  final chi2 %.9g (%+.2e rel.)  full %zu  local %zu"
      "  failed %zu  slowest step %.1f ms  final solve %.3f s\n",
      label,
      total,
      total / batch_time,
      chi2,
      (chi2 - batch_chi2) / batch_chi2,
      last.full_solves,
      last.local_solves,
      last.failed_solves,
      1e3 * last.max_step_time_s,
      last.final_solve.time_s);
  std::printf(
      "    full solves %.3f s (Ceres %.3f s, %d iterations); local %.3f s (Ceres %.3f s, "
      "%d iterations); the rest (adding, reading, the rule) %.3f s\n",
      last.full_time_s,
      last.full_ceres_time_s,
      last.full_iterations,
      last.local_time_s,
      last.local_ceres_time_s,
      last.local_iterations,
      last.steps_time_s - last.full_time_s - last.local_time_s);
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  Flags flags;
  if (!Parse(argc, argv, &flags)) {
    std::fprintf(stderr,
                 "usage: fullslam_replay_benchmark [--window N] [--probability P] "
                 "[--full-every N] [--every-pose-solve] [--repeat R] FILE...\n");
    return 2;
  }
  for (const std::string& file : flags.files) {
    fullslam::Result<fullslam::GraphDocument> doc = fullslam::ReadGraphFile(file);
    if (!doc.ok()) {
      std::fprintf(stderr, "%s: %s\n", file.c_str(), doc.status().message().c_str());
      return 1;
    }
    const fullslam::Graph& graph = doc->graph;
    std::vector<double> batch_times;
    double batch_chi2 = 0.0;
    for (int r = 0; r < flags.repeat; ++r) {
      // As `fullslam optimize` does by default: --init auto, then the solve.
      fullslam::Graph copy = graph;
      fullslam::Optimizer::Options options = flags.mapper.solver;
      const auto start = std::chrono::steady_clock::now();
      const auto init =
          fullslam::InitializeForOptimizer(&copy, fullslam::InitMethod::kAuto, false, &options);
      if (!init.ok()) {
        std::fprintf(stderr, "%s: %s\n", file.c_str(), init.status().message().c_str());
        return 1;
      }
      const auto summary = fullslam::Optimizer(options).Optimize(&copy);
      batch_times.push_back(
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
      batch_chi2 = summary.final_chi2;
    }
    const double batch = Median(batch_times);
    std::printf("%s: %zu variables, %zu factors; batch (init auto + solve) %.3f s, chi2 %.9g\n",
                file.c_str(),
                graph.variables().size(),
                graph.factors().size(),
                batch,
                batch_chi2);
    fullslam::ReplaySummary update, solve;
    if (!ReplayRow(graph,
                   flags,
                   fullslam::ReplayOptions::Step::kUpdate,
                   batch,
                   batch_chi2,
                   "update every pose",
                   &update)) {
      return 1;
    }
    if (flags.every_pose_solve) {
      if (!ReplayRow(graph,
                     flags,
                     fullslam::ReplayOptions::Step::kSolve,
                     batch,
                     batch_chi2,
                     "solve every pose",
                     &solve)) {
        return 1;
      }
      PrintNewestDifference(update, solve);
    }
  }
  return 0;
}
