// fullslam/backend/replay.h
//
// Replay: a finished graph fed to a Mapper as a pipeline would have built
// it, pose by pose — what incremental solving is measured on (the speed
// benchmark) and tested with. What it promises:
//  - poses arrive in the graph's order; with each come the factors whose
//    poses have all arrived, in the graph's order (a factor on landmarks
//    only comes with the last of its landmarks' first sightings);
//  - a pose starts where the first of its factors that links it to an
//    earlier pose puts it (that pose's current estimate composed with the
//    measurement, or with its inverse), as AddOdometry does; a pose linked
//    to nothing earlier, at the graph's value (the origin if it has none);
//  - a landmark starts where its first sighting puts it (a pose–point or
//    range–bearing factor from the pose's current estimate), else at the
//    graph's value (an error when it has none);
//  - after each pose, Mapper::Update() (ReplayOptions::Step::kUpdate) or
//    Mapper::Solve() (kSolve, the every-pose full solve to compare with),
//    then the newest pose's estimate is read; at the end one full Solve()
//    (the batch optimum of the whole graph).
// The graph is not changed. Graphs with SE(3) sensor offsets are refused.
// Thread-safety: a pure function of its arguments.
#ifndef FULLSLAM_BACKEND_REPLAY_H_
#define FULLSLAM_BACKEND_REPLAY_H_

#include <cstddef>
#include <vector>

#include "fullslam/backend/mapper.h"
#include "fullslam/backend/optimizer.h"
#include "fullslam/common/status.h"
#include "fullslam/graph/graph.h"

namespace fullslam {

struct ReplayOptions {
  enum class Step {
    kUpdate,  // Mapper::Update() after each pose.
    kSolve,   // Mapper::Solve() after each pose.
  };
  Step step = Step::kUpdate;
};

struct ReplaySummary {
  std::size_t poses = 0;
  std::size_t factors = 0;
  // The solves of the steps (the final one not counted).
  std::size_t full_solves = 0;
  std::size_t local_solves = 0;
  std::size_t failed_solves = 0;
  // Where the steps' time went: the solves' own time (Summary::time_s) and
  // Ceres's share of it (solve_time_s), and the iterations, full and local.
  double full_time_s = 0.0, full_ceres_time_s = 0.0;
  double local_time_s = 0.0, local_ceres_time_s = 0.0;
  int full_iterations = 0, local_iterations = 0;
  double steps_time_s = 0.0;     // Every step: adding, solving, reading the pose.
  double max_step_time_s = 0.0;  // The slowest step.
  double total_time_s = 0.0;     // Steps plus the final solve.
  Optimizer::Summary final_solve;
  // The newest pose's estimate after each step, as a pipeline reads it.
  std::vector<Variable> newest;
  Graph graph;  // The Mapper's graph after the final solve.
};

// Replays `graph` into a Mapper built
// with `options`. Errors: invalid options or graph, SE(3) offsets, a factor
// the Mapper refuses.
Result<ReplaySummary> Replay(const Graph& graph,
                             const Mapper::Options& options,
                             const ReplayOptions& replay = {});

}  // namespace fullslam

#endif  // FULLSLAM_BACKEND_REPLAY_H_
