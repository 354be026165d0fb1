#include "fullslam/slam/consistency.h"

#include <map>
#include <utility>

#include <Eigen/Cholesky>
#include <nlohmann/json.hpp>

#include "fullslam/io/graph_io.h"
#include "fullslam/slam/online_slam.h"

namespace fullslam {
namespace {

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

// What one run adds to the campaign.
struct RunNees {
  std::vector<double> ekf, graph, times;
  std::vector<double> ekf_landmarks, graph_landmarks;  // Per landmark.
};

// The newest pose's NEES at every solve with a marginal, by both.
void PoseNees(const OnlineSlam& slam, const SensorLog& log, RunNees* out) {
  std::map<double, Pose2> truth;
  for (const auto& rec : log.records) {
    if (const auto* t = std::get_if<TruthRecord>(&rec)) truth[t->time_s] = t->pose;
  }
  std::map<double, const EkfFrontEnd::PoseEstimate*> ekf_at;
  for (const auto& e : slam.frontend().trajectory()) ekf_at[e.time_s] = &e;
  const std::vector<TimedPose> graph_poses = slam.GraphTrajectory();
  for (const auto& s : slam.solves()) {
    if (!s.newest_covariance) continue;
    const double t = graph_poses[static_cast<std::size_t>(s.newest_pose)].time_s;
    auto gt = truth.find(t);
    auto ekf = ekf_at.find(t);
    if (gt == truth.end() || ekf == ekf_at.end()) continue;
    out->graph.push_back(Nees(s.newest_estimate.Minus(gt->second), *s.newest_covariance));
    out->ekf.push_back(Nees(ekf->second->pose.Minus(gt->second), ekf->second->covariance));
    out->times.push_back(t);
  }
}

// Every final graph landmark's NEES by the EKF's covariance and the graph's marginal.
Status LandmarkNees(OnlineSlam* slam, const SensorLog& log, RunNees* out) {
  const auto graph_landmarks = slam->GraphLandmarks();
  std::vector<Key> keys;
  std::vector<int> ids;
  for (const auto& [id, p] : graph_landmarks) {
    keys.push_back(slam->landmark_id_offset() + id);
    ids.push_back(id);
  }
  auto marginals = slam->mutable_mapper().Marginals(keys);
  if (!marginals.ok()) return marginals.status();
  const auto& landmarks = slam->frontend().landmarks();
  const auto& ekf = slam->frontend().ekf();
  for (std::size_t k = 0; k < ids.size(); ++k) {
    int index = -1;
    for (std::size_t i = 0; i < landmarks.size(); ++i) {
      if (landmarks[i].id == ids[k]) index = static_cast<int>(i);
    }
    if (index < 0) continue;
    auto truth = log.landmarks.find(landmarks[static_cast<std::size_t>(index)].true_id);
    if (truth == log.landmarks.end()) continue;
    out->graph_landmarks.push_back(
        Nees(graph_landmarks.at(ids[k]) - truth->second, marginals.value()[k]));
    out->ekf_landmarks.push_back(
        Nees(ekf.landmark(index) - truth->second, ekf.landmark_covariance(index)));
  }
  return Status::Ok();
}

Result<RunNees> RunOne(const CampaignOptions& options, int r) {
  Simulator::Options sim;
  sim.world = options.world;
  sim.steps = options.steps;
  sim.seed = options.seed + static_cast<std::uint64_t>(r);
  auto log = Simulator(sim).Run();
  if (!log.ok()) return log.status();
  OnlineSlam::Options slam_options;
  slam_options.frontend.association = options.association;
  slam_options.solve_every = options.solve_every;
  slam_options.marginals = true;
  if (options.keep_going) {
    slam_options.solver.callback = [keep_going = options.keep_going](
                                       const Optimizer::IterationReport&) { return keep_going(); };
  }
  OnlineSlam slam(*log, slam_options);
  if (Status s = slam.Run(*log); !s.ok()) return s;
  RunNees nees;
  PoseNees(slam, *log, &nees);
  if (Status s = LandmarkNees(&slam, *log, &nees); !s.ok()) return s;
  return nees;
}

}  // namespace

Status CampaignOptions::Validate() const {
  if (runs < 1) return Status::InvalidArgument("--runs must be >= 1");
  if (steps < 1) return Status::InvalidArgument("steps must be >= 1");
  if (solve_every < 1) return Status::InvalidArgument("solve_every must be >= 1");
  if (!(probability > 0 && probability < 1)) {
    return Status::InvalidArgument("probability must be in (0, 1)");
  }
  return Status::Ok();
}

Result<ConsistencyCampaign> RunConsistencyCampaign(const CampaignOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  ConsistencyCampaign c;
  c.options = options;
  std::vector<std::vector<double>> ekf_series, graph_series;
  double ekf_landmark_sum = 0, graph_landmark_sum = 0;
  for (int r = 0; r < options.runs; ++r) {
    auto run = RunOne(options, r);
    if (!run.ok()) {
      // Cancellation ends the campaign; any other failure (a rank-deficient
      // marginal, say) is one run's: recorded, and the campaign goes on.
      if (run.status().code() == StatusCode::kCancelled ||
          (options.keep_going && !options.keep_going())) {
        return Status(run.status().code(),
                      "run " + std::to_string(r) + ": " + run.status().message());
      }
      c.failed_runs.push_back(
          {r, options.seed + static_cast<std::uint64_t>(r), run.status().message()});
      if (options.progress) options.progress(r + 1, options.runs);
      continue;
    }
    if (ekf_series.empty()) c.step_times_s = run->times;
    ekf_series.push_back(std::move(run->ekf));
    graph_series.push_back(std::move(run->graph));
    // Summed in the order they come, over all runs.
    for (double nees : run->ekf_landmarks) ekf_landmark_sum += nees;
    for (double nees : run->graph_landmarks) graph_landmark_sum += nees;
    c.landmark_count += run->ekf_landmarks.size();
    if (options.progress) options.progress(r + 1, options.runs);
  }
  c.succeeded_runs = static_cast<int>(ekf_series.size());
  if (c.succeeded_runs == 0) {
    const auto& first = c.failed_runs.front();
    return Status::SolverFailure("every run failed; run " + std::to_string(first.run) + " (seed " +
                                 std::to_string(first.seed) + "): " + first.reason);
  }
  c.ekf_pose = SummarizeMonteCarlo(ekf_series, 3, options.probability);
  c.graph_pose = SummarizeMonteCarlo(graph_series, 3, options.probability);
  // Without landmarks there is no chi-square with 0 dof to bound (Boost
  // throws): the bounds and averages stay 0.
  if (c.landmark_count > 0) {
    const auto bounds = ChiSquareBounds(2, static_cast<int>(c.landmark_count), options.probability);
    c.landmark_lower = bounds.first;
    c.landmark_upper = bounds.second;
    const auto n = static_cast<double>(c.landmark_count);
    c.ekf_landmark_nees = ekf_landmark_sum / n;
    c.graph_landmark_nees = graph_landmark_sum / n;
  }
  return c;
}

std::string ConsistencyCampaign::ToJson() const {
  nlohmann::json j;
  j["world"] = ToString(options.world);
  j["runs"] = options.runs;
  j["succeeded_runs"] = succeeded_runs;
  nlohmann::json failed = nlohmann::json::array();
  for (const auto& f : failed_runs) {
    failed.push_back({{"run", f.run}, {"seed", f.seed}, {"reason", f.reason}});
  }
  j["failed_runs"] = {{"count", failed_runs.size()}, {"runs", failed}};
  j["seed"] = options.seed;
  j["steps"] = options.steps;
  j["solve_every"] = options.solve_every;
  j["association"] = ToString(options.association);
  j["probability"] = options.probability;
  j["step_times_s"] = step_times_s;
  j["pose_nees"] = {{"ekf", SummaryJson(ekf_pose, 3)}, {"graph", SummaryJson(graph_pose, 3)}};
  j["landmark_nees"] = {{"count", landmark_count},
                        {"ekf", ekf_landmark_nees},
                        {"graph", graph_landmark_nees},
                        {"lower", landmark_lower},
                        {"upper", landmark_upper}};
  return j.dump(2);
}

void ConsistencyCampaign::WriteCsv(std::ostream& csv) const {
  csv << "time_s,ekf_nees,graph_nees,lower,upper\n";
  for (std::size_t k = 0; k < ekf_pose.average.size() && k < graph_pose.average.size(); ++k) {
    csv << FormatDouble(k < step_times_s.size() ? step_times_s[k] : 0.0) << ','
        << FormatDouble(ekf_pose.average[k]) << ',' << FormatDouble(graph_pose.average[k]) << ','
        << FormatDouble(ekf_pose.lower) << ',' << FormatDouble(ekf_pose.upper) << '\n';
  }
}

}  // namespace fullslam
