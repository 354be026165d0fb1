#include "fullslam/backend/replay.h"

#include <algorithm>
#include <chrono>
#include <limits>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <vector>

#include "fullslam/geometry/range_bearing.h"

namespace fullslam {
namespace {

constexpr std::size_t kNever = std::numeric_limits<std::size_t>::max();

// The poses in arrival order and, per pose, the factors that come with it.
struct Schedule {
  std::vector<Key> poses;
  std::unordered_map<Key, std::size_t> arrival;  // Pose → its step.
  std::vector<std::vector<std::size_t>> factors;
};

Schedule MakeSchedule(const Graph& graph) {
  Schedule s;
  for (const Variable& v : graph.variables()) {
    if (!IsPose(v.type)) continue;
    s.arrival[v.id] = s.poses.size();
    s.poses.push_back(v.id);
  }
  const auto& factors = graph.factors();
  std::vector<std::size_t> step(factors.size(), kNever);
  std::unordered_map<Key, std::size_t> first_seen;  // Landmark → step of its first sighting.
  for (std::size_t k = 0; k < factors.size(); ++k) {
    for (int slot = 0; slot < factors[k].num_keys(); ++slot) {
      const auto it = s.arrival.find(factors[k].key(slot));
      if (it == s.arrival.end()) continue;
      step[k] = step[k] == kNever ? it->second : std::max(step[k], it->second);
    }
    if (step[k] == kNever) continue;
    for (int slot = 0; slot < factors[k].num_keys(); ++slot) {
      const Key id = factors[k].key(slot);
      if (s.arrival.count(id) != 0) continue;
      auto [it, fresh] = first_seen.emplace(id, step[k]);
      if (!fresh) it->second = std::min(it->second, step[k]);
    }
  }
  s.factors.resize(s.poses.size());
  for (std::size_t k = 0; k < factors.size(); ++k) {
    if (step[k] == kNever) {  // Landmarks only: with the last one's first sighting.
      step[k] = 0;
      for (int slot = 0; slot < factors[k].num_keys(); ++slot) {
        const auto it = first_seen.find(factors[k].key(slot));
        if (it != first_seen.end()) step[k] = std::max(step[k], it->second);
      }
    }
    s.factors[step[k]].push_back(k);
  }
  return s;
}

Pose3 MeasuredPose3(const Factor& f) {
  Variable v = Variable::FromPose3(0, Pose3());
  v.value = f.measurement;
  return v.AsPose3();
}

// Where `fresh` starts: chained off the first factor of `step` that links
// it to an earlier pose, else the graph's value.
Variable PlacePose(const Graph& graph,
                   const Mapper& mapper,
                   const std::vector<std::size_t>& step,
                   Key fresh) {
  Variable v = graph.variable(fresh);
  if (!v.has_estimate) {  // Where a g2o reader puts a first vertex.
    v = v.type == VariableType::kPose2 ? Variable::FromPose2(fresh, Pose2())
                                       : Variable::FromPose3(fresh, Pose3());
    v.fixed = graph.variable(fresh).fixed;
  }
  for (std::size_t k : step) {
    const Factor& f = graph.factors()[k];
    if (f.type != FactorType::kBetweenPose2 && f.type != FactorType::kBetweenPose3) continue;
    const bool forward = f.keys[1] == fresh;
    const Key other = forward ? f.keys[0] : f.keys[1];
    if (other == fresh || !mapper.graph().HasVariable(other)) continue;
    const Variable& from = mapper.graph().variable(other);
    if (f.type == FactorType::kBetweenPose2) {
      const Pose2 z(f.measurement[0], f.measurement[1], f.measurement[2]);
      v.SetPose2(from.AsPose2() * (forward ? z : z.Inverse()));
    } else {
      const Pose3 z = MeasuredPose3(f);
      const Variable placed =
          Variable::FromPose3(fresh, from.AsPose3() * (forward ? z : z.Inverse()));
      v.value = placed.value;
      v.has_estimate = true;
    }
    break;
  }
  return v;
}

// Where landmark `fresh` starts: where the first sighting of it among
// `step`'s factors (a pose–point or range–bearing factor from a pose the
// mapper has) puts it, else the graph's value.
Variable PlaceLandmark(const Graph& graph,
                       const Mapper& mapper,
                       const std::vector<std::size_t>& step,
                       Key fresh) {
  Variable v = graph.variable(fresh);
  for (std::size_t k : step) {
    const Factor& f = graph.factors()[k];
    const bool sighting = f.type == FactorType::kPosePoint2 || f.type == FactorType::kRangeBearing2;
    if (!sighting || f.keys[1] != fresh || !mapper.graph().HasVariable(f.keys[0])) continue;
    const Pose2 pose = mapper.graph().variable(f.keys[0]).AsPose2();
    const Eigen::Vector2d z(f.measurement[0], f.measurement[1]);
    v.SetPoint2(f.type == FactorType::kPosePoint2 ? pose.TransformFrom(z)
                                                  : InverseRangeBearing(pose, z));
    break;
  }
  return v;
}

// Adds step t's pose, landmarks and factors.
Status AddStep(const Graph& graph, const Schedule& schedule, std::size_t t, Mapper* mapper) {
  const Key pose = schedule.poses[t];
  if (Status s = mapper->AddVariable(PlacePose(graph, *mapper, schedule.factors[t], pose));
      !s.ok()) {
    return s;
  }
  for (std::size_t k : schedule.factors[t]) {
    const Factor& f = graph.factors()[k];
    for (int slot = 0; slot < f.num_keys(); ++slot) {
      const Key id = f.key(slot);
      if (mapper->graph().HasVariable(id)) continue;
      const Variable placed = PlaceLandmark(graph, *mapper, schedule.factors[t], id);
      if (Status s = mapper->AddVariable(placed); !s.ok()) return s;
    }
    if (Result<FactorId> r = mapper->AddFactor(f); !r.ok()) {
      return Status::InvalidArgument("factor " + std::to_string(k) + ": " + r.status().message());
    }
  }
  return Status::Ok();
}

}  // namespace

Result<ReplaySummary> Replay(const Graph& graph,
                             const Mapper::Options& options,
                             const ReplayOptions& replay) {
  if (!graph.se3_offsets().empty()) {
    return Status::InvalidArgument("replay: graphs with SE(3) sensor offsets are not replayed");
  }
  const ValidationReport report = graph.Validate();
  if (!report.ok()) return Status::InvalidGraph(report.ToString(5));
  Mapper::Options mapper_options = options;
  mapper_options.solve_every = 0;  // The replay solves after every pose itself.
  Result<Mapper> created = Mapper::Create(mapper_options);
  if (!created.ok()) return created.status();
  Mapper mapper = std::move(created).value();
  const Schedule schedule = MakeSchedule(graph);
  if (schedule.poses.empty()) return Status::InvalidArgument("replay: the graph has no pose");
  ReplaySummary summary;
  summary.poses = schedule.poses.size();
  summary.factors = graph.factors().size();
  const auto start = std::chrono::steady_clock::now();
  for (std::size_t t = 0; t < schedule.poses.size(); ++t) {
    const auto step_start = std::chrono::steady_clock::now();
    if (Status s = AddStep(graph, schedule, t, &mapper); !s.ok()) return s;
    const Optimizer::Summary solve =
        replay.step == ReplayOptions::Step::kUpdate ? mapper.Update() : mapper.Solve();
    if (!solve.ok()) {
      ++summary.failed_solves;
    } else if (solve.local) {
      ++summary.local_solves;
      summary.local_time_s += solve.time_s;
      summary.local_ceres_time_s += solve.solve_time_s;
      summary.local_iterations += solve.iterations;
    } else {
      ++summary.full_solves;
      summary.full_time_s += solve.time_s;
      summary.full_ceres_time_s += solve.solve_time_s;
      summary.full_iterations += solve.iterations;
    }
    // What a pipeline does after each update: read the newest pose.
    const Key newest = schedule.poses[t];
    if (mapper.graph().variable(newest).type == VariableType::kPose2) {
      summary.newest.push_back(Variable::FromPose2(newest, mapper.Pose2Estimate(newest).value()));
    } else {
      summary.newest.push_back(Variable::FromPose3(newest, mapper.Pose3Estimate(newest).value()));
    }
    const double step_time =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - step_start).count();
    summary.max_step_time_s = std::max(summary.max_step_time_s, step_time);
  }
  summary.steps_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  summary.final_solve = mapper.Solve();
  summary.total_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  summary.graph = mapper.graph();
  return summary;
}

}  // namespace fullslam
