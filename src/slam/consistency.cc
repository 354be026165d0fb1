#include "fullslam/slam/consistency.h"

#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <utility>

#include <Eigen/Cholesky>
#include <nlohmann/json.hpp>

#include "fullslam/io/graph_io.h"
#include "fullslam/slam/online_slam.h"

namespace fullslam {
namespace {

// A double as JSON that reads back to the same bits: nlohmann writes the
// shortest round-trip form; it would write a non-finite one as null.
nlohmann::json ExactNumber(double v) {
  if (std::isfinite(v)) return v;
  if (std::isnan(v)) return "nan";
  return v > 0 ? "inf" : "-inf";
}

nlohmann::json ExactNumbers(const std::vector<double>& values) {
  nlohmann::json out = nlohmann::json::array();
  for (double v : values) out.push_back(ExactNumber(v));
  return out;
}

nlohmann::json SummaryJson(const MonteCarloSummary& s, int dof) {
  // A filter that claims no uncertainty somewhere has NEES +∞ there: "inf".
  return {{"dof", dof},
          {"average", ExactNumbers(s.average)},
          {"runs", s.runs},
          {"lower", s.lower},
          {"upper", s.upper},
          {"fraction_inside", s.fraction_inside},
          {"overall_average", ExactNumber(s.overall_average)}};
}

using RunScores = ConsistencyRunScores;
using RunNees = ConsistencyRun;

std::map<double, Pose2> TruthPoses(const SensorLog& log) {
  std::map<double, Pose2> truth;
  for (const auto& rec : log.records) {
    if (const auto* t = std::get_if<TruthRecord>(&rec)) truth[t->time_s] = t->pose;
  }
  return truth;
}

// Position RMSE of (time, position) estimates against the truth at the same times.
template <typename Poses, typename Get>
double PositionRmse(const Poses& poses, const std::map<double, Pose2>& truth, Get get) {
  double sum = 0.0;
  int n = 0;
  for (const auto& p : poses) {
    const auto [time_s, position] = get(p);
    auto gt = truth.find(time_s);
    if (gt == truth.end()) continue;
    sum += (position - gt->second.translation()).squaredNorm();
    ++n;
  }
  return n > 0 ? std::sqrt(sum / n) : 0.0;
}

// One online estimator behind the front end on the log, scored at `times`.
RunScores ScoreFilter(const EkfFrontEnd::Options& frontend_options,
                      const SensorLog& log,
                      const std::vector<double>& times) {
  RunScores out;
  EkfFrontEnd frontend(log, frontend_options);
  const auto start = std::chrono::steady_clock::now();
  const Status status = frontend.Run(log);
  out.time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (!status.ok()) return out;  // Scored as far as it went.
  const std::map<double, Pose2> truth = TruthPoses(log);
  std::map<double, const EkfFrontEnd::PoseEstimate*> at;
  for (const auto& e : frontend.trajectory()) at[e.time_s] = &e;
  for (double t : times) {
    auto gt = truth.find(t);
    auto e = at.find(t);
    if (gt == truth.end() || e == at.end()) continue;
    out.pose.push_back(Nees(e->second->pose.Minus(gt->second), e->second->covariance));
  }
  out.ate = PositionRmse(frontend.trajectory(), truth, [](const EkfFrontEnd::PoseEstimate& e) {
    return std::make_pair(e.time_s, e.pose.translation());
  });
  const OnlineEstimator& f = frontend.estimator();
  std::vector<int> indices;
  std::vector<Eigen::Vector2d> errors;
  for (std::size_t k = 0; k < frontend.landmarks().size(); ++k) {
    auto gt = log.landmarks.find(frontend.landmarks()[k].true_id);
    if (gt == log.landmarks.end()) continue;
    const int i = static_cast<int>(k);
    errors.emplace_back(f.landmark(i) - gt->second);
    indices.push_back(i);
    out.landmarks.push_back(Nees(errors.back(), f.landmark_covariance(i)));
    out.map += errors.back().squaredNorm();
  }
  if (!indices.empty()) {
    Eigen::VectorXd e(2 * static_cast<Eigen::Index>(errors.size()));
    for (std::size_t k = 0; k < errors.size(); ++k) {
      e.segment<2>(2 * static_cast<Eigen::Index>(k)) = errors[k];
    }
    out.joint = Nees(e, f.JointLandmarkCovariance(indices));
    out.joint_dof = static_cast<int>(e.size());
    out.map = std::sqrt(out.map / static_cast<double>(errors.size()));
  }
  return out;
}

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

// The graph's landmark scores over every final landmark with a truth: per
// landmark, jointly (its joint marginal), the map error and the ATE.
Status GraphScores(OnlineSlam* slam, const SensorLog& log, RunNees* out) {
  RunScores& g = out->graph_scores;
  g.pose = out->graph;
  const std::map<double, Pose2> truth = TruthPoses(log);
  g.ate = PositionRmse(slam->GraphTrajectory(), truth, [](const TimedPose& p) {
    return std::make_pair(p.time_s, Eigen::Vector2d(p.translation.head<2>()));
  });
  std::map<int, int> true_id_of;
  for (const auto& l : slam->frontend().landmarks()) true_id_of[l.id] = l.true_id;
  std::vector<Key> keys;
  std::vector<Eigen::Vector2d> errors;
  for (const auto& [id, p] : slam->GraphLandmarks()) {
    auto t = true_id_of.find(id);
    if (t == true_id_of.end()) continue;
    auto gt = log.landmarks.find(t->second);
    if (gt == log.landmarks.end()) continue;
    keys.push_back(slam->landmark_id_offset() + id);
    errors.emplace_back(p - gt->second);
  }
  if (keys.empty()) return Status::Ok();
  auto joint = slam->mutable_mapper().JointMarginal(keys);
  if (!joint.ok()) return joint.status();
  Eigen::VectorXd e(2 * static_cast<Eigen::Index>(errors.size()));
  for (std::size_t k = 0; k < errors.size(); ++k) {
    const auto b = 2 * static_cast<Eigen::Index>(k);
    e.segment<2>(b) = errors[k];
    g.landmarks.push_back(Nees(errors[k], joint->block<2, 2>(b, b)));
    g.map += errors[k].squaredNorm();
  }
  g.joint = Nees(e, *joint);
  g.joint_dof = static_cast<int>(e.size());
  g.map = std::sqrt(g.map / static_cast<double>(errors.size()));
  return Status::Ok();
}

// The log of run r: its own seed, the noise scaled.
Result<SensorLog> SimulateRun(const CampaignOptions& options, int r) {
  Simulator::Options sim;
  sim.world = options.world;
  sim.steps = options.steps;
  sim.seed = options.seed + static_cast<std::uint64_t>(r);
  sim.odom_sigma_xy *= options.noise_scale;
  sim.odom_sigma_theta *= options.noise_scale;
  sim.range_sigma *= options.noise_scale;
  sim.bearing_sigma *= options.noise_scale;
  return Simulator(sim).Run();
}

}  // namespace

Result<ConsistencyRun> RunConsistencyRun(const CampaignOptions& options, int r) {
  if (Status s = options.Validate(); !s.ok()) return s;
  if (r < 0 || r >= options.runs) {
    return Status::InvalidArgument("run " + std::to_string(r) + " is not in [0, " +
                                   std::to_string(options.runs) + ")");
  }
  auto log = SimulateRun(options, r);
  if (!log.ok()) return log.status();
  OnlineSlam::Options slam_options;
  slam_options.frontend.association = options.association;
  slam_options.solve_every = options.solve_every;
  slam_options.marginals = true;
  // Campaigns run one shard per core already: one thread per run.
  slam_options.pipeline = false;
  if (options.keep_going) {
    slam_options.solver.callback = [keep_going = options.keep_going](
                                       const Optimizer::IterationReport&) { return keep_going(); };
  }
  OnlineSlam slam(*log, slam_options);
  const auto start = std::chrono::steady_clock::now();
  if (Status s = slam.Run(*log); !s.ok()) return s;
  const double graph_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  RunNees nees;
  PoseNees(slam, *log, &nees);
  if (Status s = LandmarkNees(&slam, *log, &nees); !s.ok()) return s;
  if (!options.filters.empty()) {
    if (Status s = GraphScores(&slam, *log, &nees); !s.ok()) return s;
    nees.graph_scores.time_s = graph_time_s;
  }
  for (EstimatorKind kind : options.filters) {
    EkfFrontEnd::Options frontend = slam_options.frontend;
    frontend.estimator = options.filter_options;
    frontend.estimator.kind = kind;
    nees.filters.push_back(ScoreFilter(frontend, *log, nees.times));
  }
  return nees;
}

namespace {

// One estimator's runs summed into its campaign scores.
ConsistencyCampaign::EstimatorScores Summarize(const std::string& name,
                                               const std::vector<RunScores>& runs,
                                               double probability) {
  ConsistencyCampaign::EstimatorScores s;
  s.name = name;
  std::vector<std::vector<double>> series;
  std::vector<double> run_averages;
  double landmark_sum = 0.0, joint_sum = 0.0;
  long landmarks = 0, joint_dof = 0;
  for (const RunScores& r : runs) {
    series.push_back(r.pose);
    double run_sum = 0.0;
    for (double nees : r.landmarks) run_sum += nees;
    landmark_sum += run_sum;
    landmarks += static_cast<long>(r.landmarks.size());
    if (!r.landmarks.empty())
      run_averages.push_back(run_sum / static_cast<double>(r.landmarks.size()));
    joint_sum += r.joint;
    joint_dof += r.joint_dof;
    s.ate_rmse += r.ate / static_cast<double>(runs.size());
    s.map_rmse += r.map / static_cast<double>(runs.size());
    s.time_s += r.time_s / static_cast<double>(runs.size());
  }
  s.pose = SummarizeMonteCarlo(series, 3, probability);
  if (landmarks > 0) s.landmark_nees = landmark_sum / static_cast<double>(landmarks);
  if (!run_averages.empty()) {
    const auto m = static_cast<double>(run_averages.size());
    double mean = 0.0, var = 0.0;
    for (double a : run_averages) mean += a / m;
    for (double a : run_averages) var += (a - mean) * (a - mean) / std::max(m - 1.0, 1.0);
    const double half = 1.96 * std::sqrt(var / m);
    s.run_average_mean = mean;
    s.run_average_lower = mean - half;
    s.run_average_upper = mean + half;
  }
  if (joint_dof > 0) {
    const auto n = static_cast<double>(joint_dof);
    s.joint_nees_per_dof = joint_sum / n;
    s.joint_lower = ChiSquareQuantile((1.0 - probability) / 2, static_cast<int>(joint_dof)) / n;
    s.joint_upper = ChiSquareQuantile((1.0 + probability) / 2, static_cast<int>(joint_dof)) / n;
  }
  return s;
}

}  // namespace

Status CampaignOptions::Validate() const {
  if (runs < 1) return Status::InvalidArgument("--runs must be >= 1");
  if (steps < 1) return Status::InvalidArgument("steps must be >= 1");
  if (solve_every < 1) return Status::InvalidArgument("solve_every must be >= 1");
  if (!(probability > 0 && probability < 1)) {
    return Status::InvalidArgument("probability must be in (0, 1)");
  }
  if (!(noise_scale > 0 && noise_scale <= 1e3)) {
    return Status::InvalidArgument("noise_scale must be in (0, 1000]");
  }
  return Status::Ok();
}

Result<ConsistencyCampaign> RunConsistencyCampaign(const CampaignOptions& options) {
  if (Status s = options.Validate(); !s.ok()) return s;
  std::vector<ConsistencyRunOutcome> outcomes;
  for (int r = 0; r < options.runs; ++r) {
    auto run = RunConsistencyRun(options, r);
    // Cancellation ends the campaign; any other failure (a rank-deficient
    // marginal, say) is one run's: recorded, and the campaign goes on.
    if (!run.ok() && (run.status().code() == StatusCode::kCancelled ||
                      (options.keep_going && !options.keep_going()))) {
      return Status(run.status().code(),
                    "run " + std::to_string(r) + ": " + run.status().message());
    }
    ConsistencyRunOutcome outcome;
    outcome.run = r;
    if (run.ok()) {
      outcome.result = std::move(*run);
    } else {
      outcome.failure = run.status().message();
    }
    outcomes.push_back(std::move(outcome));
    if (options.progress) options.progress(r + 1, options.runs);
  }
  return SummarizeConsistencyRuns(options, outcomes);
}

Result<ConsistencyCampaign> SummarizeConsistencyRuns(
    const CampaignOptions& options, const std::vector<ConsistencyRunOutcome>& outcomes) {
  if (Status s = options.Validate(); !s.ok()) return s;
  ConsistencyCampaign c;
  c.options = options;
  std::vector<std::vector<double>> ekf_series, graph_series;
  std::vector<std::vector<RunScores>> filter_runs(options.filters.size());
  std::vector<RunScores> graph_runs;
  double ekf_landmark_sum = 0, graph_landmark_sum = 0;
  for (const ConsistencyRunOutcome& outcome : outcomes) {
    if (!outcome.result) {
      c.failed_runs.push_back(
          {outcome.run, options.seed + static_cast<std::uint64_t>(outcome.run), outcome.failure});
      continue;
    }
    const ConsistencyRun& run = *outcome.result;
    if (run.filters.size() != options.filters.size()) {
      return Status::InvalidArgument("run " + std::to_string(outcome.run) + " scored " +
                                     std::to_string(run.filters.size()) + " filters, expected " +
                                     std::to_string(options.filters.size()));
    }
    if (ekf_series.empty()) c.step_times_s = run.times;
    for (std::size_t f = 0; f < options.filters.size(); ++f)
      filter_runs[f].push_back(run.filters[f]);
    graph_runs.push_back(run.graph_scores);
    ekf_series.push_back(run.ekf);
    graph_series.push_back(run.graph);
    // Summed in the order they come, over all runs.
    for (double nees : run.ekf_landmarks) ekf_landmark_sum += nees;
    for (double nees : run.graph_landmarks) graph_landmark_sum += nees;
    c.landmark_count += run.ekf_landmarks.size();
  }
  c.succeeded_runs = static_cast<int>(ekf_series.size());
  if (c.succeeded_runs == 0) {
    if (c.failed_runs.empty()) return Status::InvalidArgument("no run to summarize");
    const auto& first = c.failed_runs.front();
    return Status::SolverFailure("every run failed; run " + std::to_string(first.run) + " (seed " +
                                 std::to_string(first.seed) + "): " + first.reason);
  }
  for (std::size_t f = 0; f < options.filters.size(); ++f) {
    c.estimators.push_back(
        Summarize(ToString(options.filters[f]), filter_runs[f], options.probability));
  }
  if (!options.filters.empty()) {
    c.estimators.push_back(Summarize("graph", graph_runs, options.probability));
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

std::string ConsistencyCampaign::ToJson(bool times) const {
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
  if (options.noise_scale != 1.0) j["noise_scale"] = options.noise_scale;
  j["association"] = ToString(options.association);
  j["probability"] = options.probability;
  j["step_times_s"] = step_times_s;
  j["pose_nees"] = {{"ekf", SummaryJson(ekf_pose, 3)}, {"graph", SummaryJson(graph_pose, 3)}};
  j["landmark_nees"] = {{"count", landmark_count},
                        {"ekf", ExactNumber(ekf_landmark_nees)},
                        {"graph", ExactNumber(graph_landmark_nees)},
                        {"lower", landmark_lower},
                        {"upper", landmark_upper}};
  nlohmann::json estimators_json = nlohmann::json::array();
  for (const auto& e : estimators) {
    estimators_json.push_back({{"name", e.name},
                               {"pose_nees", SummaryJson(e.pose, 3)},
                               {"landmark_nees", ExactNumber(e.landmark_nees)},
                               {"run_average",
                                {{"mean", ExactNumber(e.run_average_mean)},
                                 {"lower", ExactNumber(e.run_average_lower)},
                                 {"upper", ExactNumber(e.run_average_upper)}}},
                               {"joint",
                                {{"nees_per_dof", ExactNumber(e.joint_nees_per_dof)},
                                 {"lower", e.joint_lower},
                                 {"upper", e.joint_upper}}},
                               {"ate_rmse", e.ate_rmse},
                               {"map_rmse", e.map_rmse}});
    if (times) estimators_json.back()["time_s"] = e.time_s;
  }
  j["estimators"] = estimators_json;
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

void ConsistencyCampaign::WriteEstimatorsCsv(std::ostream& csv) const {
  csv << "time_s";
  for (const auto& e : estimators) csv << ',' << e.name;
  csv << ",lower,upper\n";
  const std::size_t steps = estimators.empty() ? 0 : estimators.front().pose.average.size();
  for (std::size_t k = 0; k < steps; ++k) {
    csv << FormatDouble(k < step_times_s.size() ? step_times_s[k] : 0.0);
    for (const auto& e : estimators) {
      csv << ',' << FormatDouble(k < e.pose.average.size() ? e.pose.average[k] : 0.0);
    }
    csv << ',' << FormatDouble(estimators.front().pose.lower) << ','
        << FormatDouble(estimators.front().pose.upper) << '\n';
  }
}

}  // namespace fullslam

namespace fullslam {
namespace {

Result<double> ReadNumber(const nlohmann::json& v, const std::string& field) {
  if (v.is_number()) return v.get<double>();
  if (v.is_string()) {
    const auto& s = v.get_ref<const std::string&>();
    if (s == "nan") return std::numeric_limits<double>::quiet_NaN();
    if (s == "inf") return std::numeric_limits<double>::infinity();
    if (s == "-inf") return -std::numeric_limits<double>::infinity();
  }
  return Status::InvalidArgument("'" + field + "': expected a number, got " + v.dump());
}

Result<double> ReadNumberField(const nlohmann::json& j, const std::string& field) {
  if (!j.is_object() || !j.contains(field)) {
    return Status::InvalidArgument("missing field '" + field + "'");
  }
  return ReadNumber(j.at(field), field);
}

Status ReadNumbers(const nlohmann::json& j, const std::string& field, std::vector<double>* out) {
  if (!j.is_object() || !j.contains(field) || !j.at(field).is_array()) {
    return Status::InvalidArgument("missing array '" + field + "'");
  }
  out->clear();
  for (const auto& v : j.at(field)) {
    auto x = ReadNumber(v, field);
    if (!x.ok()) return x.status();
    out->push_back(*x);
  }
  return Status::Ok();
}

nlohmann::json ScoresJson(const ConsistencyRunScores& s) {
  return {{"pose", ExactNumbers(s.pose)},
          {"landmarks", ExactNumbers(s.landmarks)},
          {"joint", ExactNumber(s.joint)},
          {"joint_dof", s.joint_dof},
          {"ate", ExactNumber(s.ate)},
          {"map", ExactNumber(s.map)},
          {"time_s", ExactNumber(s.time_s)}};
}

Result<ConsistencyRunScores> ReadScores(const nlohmann::json& j) {
  ConsistencyRunScores s;
  if (Status st = ReadNumbers(j, "pose", &s.pose); !st.ok()) return st;
  if (Status st = ReadNumbers(j, "landmarks", &s.landmarks); !st.ok()) return st;
  if (!j.contains("joint_dof") || !j.at("joint_dof").is_number_integer()) {
    return Status::InvalidArgument("missing integer 'joint_dof'");
  }
  s.joint_dof = j.at("joint_dof").get<int>();
  double* fields[] = {&s.joint, &s.ate, &s.map, &s.time_s};
  const char* names[] = {"joint", "ate", "map", "time_s"};
  for (int k = 0; k < 4; ++k) {
    auto v = ReadNumberField(j, names[k]);
    if (!v.ok()) return v.status();
    *fields[k] = *v;
  }
  return s;
}

}  // namespace

std::string ConsistencyRun::ToJson() const {
  nlohmann::json j = {{"ekf", ExactNumbers(ekf)},
                      {"graph", ExactNumbers(graph)},
                      {"times", ExactNumbers(times)},
                      {"ekf_landmarks", ExactNumbers(ekf_landmarks)},
                      {"graph_landmarks", ExactNumbers(graph_landmarks)},
                      {"graph_scores", ScoresJson(graph_scores)},
                      {"filters", nlohmann::json::array()}};
  for (const auto& f : filters) j["filters"].push_back(ScoresJson(f));
  return j.dump();
}

Result<ConsistencyRun> ConsistencyRun::FromJson(const std::string& text) {
  const nlohmann::json j = nlohmann::json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) {
    return Status::InvalidArgument("a consistency run: not a JSON object");
  }
  ConsistencyRun run;
  const std::pair<const char*, std::vector<double>*> arrays[] = {
      {"ekf", &run.ekf},
      {"graph", &run.graph},
      {"times", &run.times},
      {"ekf_landmarks", &run.ekf_landmarks},
      {"graph_landmarks", &run.graph_landmarks}};
  for (const auto& [name, target] : arrays) {
    if (Status s = ReadNumbers(j, name, target); !s.ok()) {
      return Status::InvalidArgument("a consistency run: " + s.message());
    }
  }
  if (!j.contains("graph_scores") || !j.contains("filters") || !j.at("filters").is_array()) {
    return Status::InvalidArgument("a consistency run: missing 'graph_scores' or 'filters'");
  }
  auto graph = ReadScores(j.at("graph_scores"));
  if (!graph.ok())
    return Status::InvalidArgument("a consistency run: graph_scores: " + graph.status().message());
  run.graph_scores = *graph;
  for (const auto& f : j.at("filters")) {
    auto scores = ReadScores(f);
    if (!scores.ok())
      return Status::InvalidArgument("a consistency run: filters: " + scores.status().message());
    run.filters.push_back(*scores);
  }
  return run;
}

}  // namespace fullslam
