#include "fullslam/run_calibration.h"

#include <chrono>
#include <cmath>
#include <limits>
#include <optional>
#include <string>
#include <utility>

#include "fullslam/eval/association_score.h"
#include "fullslam/eval/run_metrics.h"
#include "fullslam/slam/run_evaluation.h"

namespace fullslam::tools {

void AddCalibrationFlags(CLI::App* cmd, CalibrationArgs* args) {
  CLI::Option* calibrate =
      cmd->add_flag("--calibrate-noise",
                    args->enabled,
                    "Calibrate each noise channel (odometry x, y, theta or the commands' v, omega; "
                    "range, bearing) from the final graph's residuals, then run again with it "
                    "(the EKF and the graph; scan-matching: the odometry channels)");
  cmd->add_option(
         "--calibrated-log", args->calibrated_log, "Also write the log with the calibrated noise")
      ->needs(calibrate);
  cmd->add_option("--calibration-confidence",
                  args->confidence,
                  "Confidence of the calibrated sigmas' intervals")
      ->check(Probability())
      ->capture_default_str()
      ->needs(calibrate);
  cmd->add_option("--calibration-outlier-probability",
                  args->outlier_probability,
                  "Chi-square test of each factor: those beyond this quantile are left out of "
                  "the calibration (1: none)")
      ->check(InRange(0.5, 1.0))
      ->capture_default_str()
      ->needs(calibrate);
}

RunFigures FiguresOf(const OnlineSlam& slam, const SensorLog& log, double run_time_s) {
  const OnlineRunEvaluation e = EvaluateOnlineRun(slam, log);
  RunFigures f;
  f.nis_mean = e.ekf.nis_mean;
  f.nees_pose_mean = e.ekf.nees_pose_mean;
  if (e.ekf_ate) f.ekf_ate_rmse = e.ekf_ate->rmse;
  if (e.graph_ate) f.graph_ate_rmse = e.graph_ate->rmse;
  f.graph = GraphChi2Dof(slam.mapper().graph());
  f.graph_landmarks = slam.GraphLandmarks().size();
  f.ekf_landmarks = slam.frontend().num_confirmed();
  f.run_time_s = run_time_s;
  return f;
}

Status RunCalibration::OpenOutput(const std::string& input_log) {
  return OpenOutputs({{input_log, "the input"}},
                     {{&log_file_, args_.calibrated_log, "--calibrated-log"}});
}

Result<SensorLog> RunCalibration::Calibrate(const OnlineSlam& first,
                                            const SensorLog& log,
                                            const OnlineSlam::Options& slam_options,
                                            double first_run_s) {
  const Graph& graph = first.mapper().graph();
  auto parts = VelocityNoiseParts(log, graph, slam_options.pose_per_motion);
  if (!parts.ok()) {
    notes_.push_back("no velocity parts (" + parts.status().message() + ")");
    parts = std::vector<FactorNoiseParts>();
  }
  return Calibrate(graph, slam_options.solver, *parts, log, FiguresOf(first, log, first_run_s));
}

Result<SensorLog> RunCalibration::Calibrate(const Graph& graph,
                                            const Optimizer::Options& solver,
                                            const std::vector<FactorNoiseParts>& parts,
                                            const SensorLog& log,
                                            const RunFigures& before) {
  before_ = before;
  NoiseCalibrationOptions options;
  options.solver = solver;
  options.confidence = args_.confidence;
  options.outlier_probability = args_.outlier_probability;
  auto calibration = CalibrateNoise(graph, options, parts);
  if (!calibration.ok() && !parts.empty() &&
      calibration.status().code() == StatusCode::kInvalidArgument) {
    notes_.push_back("velocity parts refused (" + calibration.status().message() +
                     "); calibrated by odometry components");
    calibration = CalibrateNoise(graph, options);
  }
  if (!calibration.ok()) return calibration.status();
  calibration_ = std::move(calibration).value();
  calibration_.calibrated_graph.reset();  // Not needed beyond this point.
  for (const std::string& note : calibration_.notes) notes_.push_back(note);
  scales_ = ScalesFromCalibration(calibration_);
  auto calibrated = ScaleLogNoise(log, scales_);
  if (!calibrated.ok()) return calibrated.status();
  calibrated->name = log.name.empty() ? "noise calibrated by fullslam run --calibrate-noise"
                                      : log.name + " (noise calibrated by fullslam run)";
  stated_ = DescribeLogNoise(log);
  calibrated_ = DescribeLogNoise(*calibrated);
  if (!args_.calibrated_log.empty()) {
    if (Status s = WriteSensorLog(*calibrated, log_file_.stream()); !s.ok()) {
      return Status(s.code(), "--calibrated-log: " + s.message());
    }
  }
  return calibrated;
}

namespace {

// A known-association EKF on `log` (LogWithAssignedIds): its figures.
Result<RunFigures> FixedDecisionRun(const SensorLog& log, const EkfFrontEnd::Options& options) {
  const auto start = std::chrono::steady_clock::now();
  EkfFrontEnd frontend(log, options);
  if (Status s = frontend.Run(log); !s.ok()) return s;
  const RunMetrics m = EvaluateRun(frontend, log);
  RunFigures f;
  f.nis_mean = m.nis_mean;
  f.nees_pose_mean = m.nees_pose_mean;
  if (m.ate) f.ekf_ate_rmse = m.ate->rmse;
  f.ekf_landmarks = frontend.num_confirmed();
  f.run_time_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  // The ids are the decisions: a known-association filter puts each
  // observation on the landmark of its id, or drops it.
  for (const AssignedObservation& o : FrontEndAssignments(frontend)) {
    if (o.true_id >= 0 && o.landmark != std::optional<long long>(o.true_id)) {
      ++f.decisions_not_repeated;
    }
  }
  return f;
}

}  // namespace

void RunCalibration::RecordFixedDecisions(const OnlineSlam& first,
                                          const SensorLog& log,
                                          const SensorLog& calibrated,
                                          EkfFrontEnd::Options frontend) {
  frontend.association = AssociationMethod::kKnown;
  // Every landmark the graph made enters, however many in one scan.
  frontend.max_new_landmarks_per_scan = std::numeric_limits<int>::max();
  const std::vector<OnlineSlam::Assignment> decisions = first.GraphAssignments();
  RunFigures figures[2];
  const SensorLog* logs[] = {&log, &calibrated};
  for (int k = 0; k < 2; ++k) {
    auto fixed = LogWithAssignedIds(*logs[k], decisions);
    auto run = fixed.ok() ? FixedDecisionRun(*fixed, frontend) : Result<RunFigures>(fixed.status());
    if (!run.ok()) {  // Reported; the calibrated run stands without it.
      notes_.push_back(std::string("the filter on the graph's decisions with the ") +
                       (k == 0 ? "stated" : "calibrated") +
                       " noise failed: " + run.status().message());
      return;
    }
    figures[k] = *run;
  }
  fixed_before_ = figures[0];
  fixed_after_ = figures[1];
}

Status RunCalibration::CheckEstimable() const {
  std::string reasons;
  for (const NoiseChannelEstimate& e : calibration_.channels) {
    if (e.estimable) return Status::Ok();
    if (e.samples + e.excluded > 0) {
      reasons += std::string(reasons.empty() ? "" : "; ") + ToString(e.channel) + ": " + e.reason;
    }
  }
  return Status::InvalidArgument(
      "--calibrate-noise: no noise channel could be estimated from the graph" +
      (reasons.empty() ? std::string(" (no odometry or sighting factors)") : " (" + reasons + ")"));
}

void RunCalibration::RecordAfter(const OnlineSlam& second,
                                 const SensorLog& calibrated,
                                 double run_time_s) {
  after_ = FiguresOf(second, calibrated, run_time_s);
}

Status RunCalibration::Commit() {
  if (args_.calibrated_log.empty()) return Status::Ok();
  if (Status s = log_file_.Commit(); !s.ok()) {
    return Status(s.code(), "--calibrated-log: " + s.message());
  }
  return Status::Ok();
}

namespace {

nlohmann::json Finite(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

nlohmann::json Optional(const std::optional<double>& v) {
  return v ? Finite(*v) : nlohmann::json();
}

nlohmann::json ChannelJson(const NoiseChannelEstimate& e) {
  nlohmann::json j = {{"estimable", e.estimable},
                      {"unit", UnitOf(e.channel)},
                      {"samples", e.samples},
                      {"excluded", e.excluded},
                      {"sigma_stated", e.sigma_stated}};
  if (!e.estimable) {
    j["reason"] = e.reason;
    j["scale"] = nullptr;
    return j;
  }
  j["scale"] = e.scale;
  j["scale_ci"] = {Finite(e.scale_ci_low), Finite(e.scale_ci_high)};
  j["scale_median"] = Optional(e.scale_median);
  j["beyond_3_sigma"] = Optional(e.beyond_3_sigma);
  j["sigma"] = e.sigma;
  j["sigma_ci"] = {Finite(e.sigma_ci_low), Finite(e.sigma_ci_high)};
  j["redundancy"] = e.redundancy;
  j["dof"] = e.dof;
  j["chi2"] = e.chi2;
  return j;
}

nlohmann::json FiguresJson(const RunFigures& f) {
  return {{"nis_mean", Optional(f.nis_mean)},
          {"nees_pose_mean", Optional(f.nees_pose_mean)},
          {"ekf_ate_rmse", Optional(f.ekf_ate_rmse)},
          {"graph_ate_rmse", Optional(f.graph_ate_rmse)},
          {"graph_chi2", f.graph.chi2},
          {"graph_dof", f.graph.dof},
          {"graph_chi2_per_dof", f.graph.PerDof()},
          {"graph_landmarks", f.graph_landmarks},
          {"ekf_landmarks", f.ekf_landmarks},
          {"run_time_s", f.run_time_s}};
}

// The filter's figures of RecordFixedDecisions.
nlohmann::json FixedFiguresJson(const RunFigures& f) {
  return {{"nis_mean", Optional(f.nis_mean)},
          {"nees_pose_mean", Optional(f.nees_pose_mean)},
          {"ekf_ate_rmse", Optional(f.ekf_ate_rmse)},
          {"ekf_landmarks", f.ekf_landmarks},
          {"decisions_not_repeated", f.decisions_not_repeated},
          {"run_time_s", f.run_time_s}};
}

// The log's own noise figures, as it states them.
nlohmann::json LogNoiseJson(const LogNoiseModel& m) {
  nlohmann::json j = {{"sigma_v", Optional(m.sigma_v)},
                      {"sigma_omega", Optional(m.sigma_omega)},
                      {"sigma_range", Optional(m.sigma_range)},
                      {"sigma_bearing", Optional(m.sigma_bearing)}};
  j["odom_sigma"] = m.odom_sigma
                        ? nlohmann::json{m.odom_sigma->x(), m.odom_sigma->y(), m.odom_sigma->z()}
                        : nlohmann::json();
  return j;
}

}  // namespace

nlohmann::json RunCalibration::ToJson() const {
  const NoiseCalibration& c = calibration_;
  nlohmann::json channels;
  for (const NoiseChannelEstimate& e : c.channels) channels[ToString(e.channel)] = ChannelJson(e);
  const OdometryNoiseRates& r = c.odometry_rates;
  nlohmann::json steps = nlohmann::json::array();
  for (const NoiseCalibrationStep& s : c.steps) {
    steps.push_back({{"scales", s.scales},
                     {"variance_ratios", s.variance_ratios},
                     {"excluded_odometry", s.excluded_odometry},
                     {"excluded_sightings", s.excluded_sightings}});
  }
  return {
      {"channels", channels},
      {"steps", steps},
      {"scales_applied",
       {{"odometry_x", scales_.odometry_x},
        {"odometry_y", scales_.odometry_y},
        {"odometry_theta", scales_.odometry_theta},
        {"odometry", scales_.odometry},
        {"velocity_v", scales_.velocity_v},
        {"velocity_omega", scales_.velocity_omega},
        {"range", scales_.range},
        {"bearing", scales_.bearing}}},
      {"odometry_rates",
       {{"distance_m", r.distance_m},
        {"turned_rad", r.turned_rad},
        {"x_per_sqrt_m", Optional(r.x_per_sqrt_m)},
        {"y_per_sqrt_m", Optional(r.y_per_sqrt_m)},
        {"theta_per_sqrt_m", Optional(r.theta_per_sqrt_m)},
        {"theta_per_sqrt_rad", Optional(r.theta_per_sqrt_rad)}}},
      {"log_noise", {{"stated", LogNoiseJson(stated_)}, {"calibrated", LogNoiseJson(calibrated_)}}},
      {"iterations", c.iterations},
      {"converged", c.converged},
      {"redundancy", c.exact_redundancy ? "exact" : "global_share"},
      {"effective_dof", c.effective_dof},
      {"confidence", c.confidence},
      {"outlier_probability", c.outlier_probability},
      {"excluded_odometry", c.excluded_odometry},
      {"excluded_sightings", c.excluded_sightings},
      {"calibration_graph_chi2_per_dof",
       {{"before", c.before.PerDof()}, {"after", c.after.PerDof()}}},
      {"before", FiguresJson(before_)},
      {"after", FiguresJson(after_)},
      {"fixed_decisions",
       fixed_before_ && fixed_after_ ? nlohmann::json{{"before", FixedFiguresJson(*fixed_before_)},
                                                      {"after", FixedFiguresJson(*fixed_after_)}}
                                     : nlohmann::json()},
      {"time_s", c.time_s},
      {"covariance_time_s", c.covariance_time_s},
      {"interval_time_s", c.interval_time_s},
      {"calibrated_log",
       args_.calibrated_log.empty() ? nlohmann::json() : nlohmann::json(args_.calibrated_log)},
      {"notes", notes_}};
}

namespace {

std::string Show(const std::optional<double>& v, const char* format = "%.4g") {
  if (!v) return "n/a";
  char text[64];
  std::snprintf(text, sizeof text, format, *v);
  return text;
}

}  // namespace

void RunCalibration::Print(const Console& console) const {
  const NoiseCalibration& c = calibration_;
  console.Result(
      "noise calibration: %d solves%s, %.3f s (marginals %.3f s); redundancy %s, %.0f%% "
      "intervals (%s)",
      c.iterations,
      c.converged ? "" : " (not converged)",
      c.time_s,
      c.covariance_time_s,
      c.exact_redundancy ? "exact" : "global share",
      100 * c.confidence,
      c.effective_dof ? "effective dof" : "dof = redundancy");
  std::string unused;  // Channels no factor feeds (the JSON gives their reasons).
  for (const NoiseChannelEstimate& e : c.channels) {
    if (!e.estimable && e.samples + e.excluded == 0) {
      unused += std::string(unused.empty() ? "" : ", ") + ToString(e.channel);
      continue;
    }
    if (!e.estimable) {
      console.Result("  %-15s not estimable: %s", ToString(e.channel), e.reason.c_str());
      continue;
    }
    const std::optional<double> beyond =
        e.beyond_3_sigma ? std::optional<double>(100 * *e.beyond_3_sigma) : std::nullopt;
    console.Result(
        "  %-15s scale %.3f [%.3f, %.3f] (median %s, %s%% beyond 3 sigma)  sigma %.4g %s "
        "(stated %.4g)  redundancy %.1f, dof %.1f, %zu samples, %zu excluded",
        ToString(e.channel),
        e.scale,
        e.scale_ci_low,
        e.scale_ci_high,
        Show(e.scale_median, "%.3f").c_str(),
        Show(beyond, "%.2f").c_str(),
        e.sigma,
        UnitOf(e.channel),
        e.sigma_stated,
        e.redundancy,
        e.dof,
        e.samples,
        e.excluded);
  }
  if (!unused.empty()) console.Result("  (no factors for %s)", unused.c_str());
  console.Result("  excluded by the %.1f%% chi-square test: %zu odometry factors, %zu sightings",
                 100 * c.outlier_probability,
                 c.excluded_odometry,
                 c.excluded_sightings);
  if (stated_.vel_records > 0) {
    console.Result("  log: VEL sigma per sqrt(s) v %s -> %s m/s, omega %s -> %s rad/s",
                   Show(stated_.sigma_v).c_str(),
                   Show(calibrated_.sigma_v).c_str(),
                   Show(stated_.sigma_omega).c_str(),
                   Show(calibrated_.sigma_omega).c_str());
  }
  if (stated_.odom_sigma && calibrated_.odom_sigma) {
    const Eigen::Vector3d& a = *stated_.odom_sigma;
    const Eigen::Vector3d& b = *calibrated_.odom_sigma;
    console.Result(
        "  log: ODOM sigma per record (RMS) x %.4g -> %.4g m, y %.4g -> %.4g m, theta %.4g -> "
        "%.4g rad",
        a.x(),
        b.x(),
        a.y(),
        b.y(),
        a.z(),
        b.z());
  }
  if (stated_.scans > 0) {
    console.Result("  log: sigma_range %s -> %s m, sigma_bearing %s -> %s rad",
                   Show(stated_.sigma_range).c_str(),
                   Show(calibrated_.sigma_range).c_str(),
                   Show(stated_.sigma_bearing).c_str(),
                   Show(calibrated_.sigma_bearing).c_str());
  }
  // A run without the EKF (the scan-matching front end) has no NIS.
  const std::string ekf =
      before_.nis_mean || after_.nis_mean
          ? "EKF NIS mean " + Show(before_.nis_mean) + " -> " + Show(after_.nis_mean) + "; "
          : std::string();
  const std::string ekf_ate =
      before_.ekf_ate_rmse || after_.ekf_ate_rmse
          ? ", EKF " + Show(before_.ekf_ate_rmse) + " -> " + Show(after_.ekf_ate_rmse)
          : std::string();
  console.Result("  before -> after: %sgraph chi2/dof %.4g -> %.4g; ATE graph %s -> %s%s",
                 ekf.c_str(),
                 before_.graph.PerDof(),
                 after_.graph.PerDof(),
                 Show(before_.graph_ate_rmse).c_str(),
                 Show(after_.graph_ate_rmse).c_str(),
                 ekf_ate.c_str());
  if (fixed_before_ && fixed_after_) {
    console.Result(
        "  the filter on the first run's graph decisions, fixed: EKF NIS mean %s -> %s; NEES pose "
        "%s -> %s; ATE EKF %s -> %s; decisions not repeated %zu, %zu",
        Show(fixed_before_->nis_mean).c_str(),
        Show(fixed_after_->nis_mean).c_str(),
        Show(fixed_before_->nees_pose_mean).c_str(),
        Show(fixed_after_->nees_pose_mean).c_str(),
        Show(fixed_before_->ekf_ate_rmse).c_str(),
        Show(fixed_after_->ekf_ate_rmse).c_str(),
        fixed_before_->decisions_not_repeated,
        fixed_after_->decisions_not_repeated);
  }
  for (const std::string& note : notes_) console.Note("noise calibration: " + note);
}

}  // namespace fullslam::tools
