// fullslam run LOG -o OUTDIR: online full SLAM — the EKF front end feeding a
// pose–landmark graph that Ceres solves every K steps (slam/online_slam.h).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fullslam/cli.h"
#include "fullslam/commands.h"
#include "fullslam/eval/association_score.h"
#include "fullslam/eval/trajectory_file.h"
#include "fullslam/interrupt.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/laser_run.h"
#include "fullslam/run_calibration.h"
#include "fullslam/run_outputs.h"
#include "fullslam/slam/online_slam.h"
#include "fullslam/slam/run_evaluation.h"

namespace fullslam::tools {
namespace {

struct RunArgs {
  std::string log;
  std::string output_dir;
  int solve_every = 100;
  bool solve_every_given = false;
  // Incremental solving (Mapper::IncrementalOptions); defaults as there.
  // On unless --solve-every asks for a period (then on with --incremental).
  bool incremental = false;
  bool incremental_given = false;
  int window_poses = Mapper::IncrementalOptions().window_poses;
  bool window_poses_given = false;
  std::string robust;  // KERNEL[:SCALE] on the range–bearing factors.
  FrontEndArgs frontend;
  std::string solver = "gn";
  std::string linear_solver = "auto";
  int max_iterations = 100;
  bool rebuild = false;
  bool one_thread = false;
  bool chain_odometry = false;  // New poses at chained odometry, not the filter's motion.
  bool no_covariances = false;
  bool quiet = false;
  // Landmark merging in the graph (Mapper::MergeOptions); defaults as there.
  bool merge_landmarks = false;
  double merge_significance = Mapper::MergeOptions().significance;
  double merge_radius = Mapper::MergeOptions().gating_radius;
  double merge_descriptor_tolerance = Mapper::MergeOptions().descriptor_tolerance;
  // Sighting re-association (slam/graph_association.h); defaults as there.
  bool reassociate = false;
  bool reassociate_islands = false;
  bool split_landmarks = false;
  // Without any of those four flags, the data-association front ends (nn,
  // jcbb) get all four passes; --no-back-end-association keeps none.
  bool passes_chosen = false;
  bool no_back_end_association = false;
  // summary.json's config.back_end_passes: default, none (known ids: the
  // default runs none), chosen or off.
  std::string back_end_passes = "default";
  double reassociate_significance = SightingReassociation::Options().residual_significance;
  double reassociate_radius = SightingReassociation::Options().gating_radius;
  // Its visibility test: on when a sensor range is given.
  double visibility_range = 0.0;
  double visibility_fov_deg = 360.0;
  double detection_probability = SightingReassociation::Options().visibility.detection_probability;
  int association_every = 1;  // Solves between back-end association passes.
  // --calibrate-noise and its options (run_calibration.h).
  CalibrationArgs calibration;
  std::string front_end = "landmarks";  // Or "scan-matching" (laser_run.h).
  bool no_loop_closures = false;
  LaserRunArgs laser;  // Its other flags.
};

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// A bar on a terminal, a line per 10% otherwise; both with steps per second.
class Progress {
 public:
  explicit Progress(bool quiet) : quiet_(quiet), tty_(::isatty(STDERR_FILENO) != 0) {}
  void Update(std::size_t done, std::size_t total, int steps) {
    if (quiet_ || total == 0) return;
    const double t = Seconds(start_);
    const int percent = static_cast<int>(100 * done / total);
    if (tty_) {
      if (t - last_ < 0.1 && done != total) return;
      last_ = t;
      const int width = 30, filled = percent * width / 100;
      std::fprintf(stderr,
                   "\r[%s%s] %3d%%  %d steps, %.0f steps/s",
                   std::string(static_cast<std::size_t>(filled), '#').c_str(),
                   std::string(static_cast<std::size_t>(width - filled), '.').c_str(),
                   percent,
                   steps,
                   t > 0 ? steps / t : 0.0);
      if (done == total) std::fputc('\n', stderr);
    } else if (percent / 10 > printed_ / 10 || done == total) {
      printed_ = percent;
      std::fprintf(stderr,
                   "fullslam run: %3d%% (%zu/%zu records, %d steps, %.0f steps/s)\n",
                   percent,
                   done,
                   total,
                   steps,
                   t > 0 ? steps / t : 0.0);
    }
  }

 private:
  bool quiet_, tty_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  double last_ = -1.0;
  int printed_ = 0;
};

// The period of the full solves: --solve-every when given, none otherwise
// (the incremental rule schedules them).
int PeriodicSolves(const RunArgs& args) { return args.solve_every_given ? args.solve_every : 0; }

Result<OnlineSlam::Options> SlamOptions(const RunArgs& args) {
  OnlineSlam::Options options;
  if (Status s = ApplyFrontEndArgs(args.frontend, &options.frontend); !s.ok()) return s;
  if (!args.robust.empty()) {
    auto robust = RobustLossFromString(args.robust);
    if (!robust.ok()) return Status::InvalidArgument("--robust: " + robust.status().message());
    options.landmark_robust = *robust;
  }
  auto minimizer = MinimizerTypeFromString(args.solver);
  if (!minimizer.ok()) return minimizer.status();
  auto linear = LinearSolverChoiceFromString(args.linear_solver);
  if (!linear.ok()) return linear.status();
  options.solver.minimizer = *minimizer;
  options.solver.linear_solver = *linear;
  options.solver.max_iterations = args.max_iterations;
  options.solver.callback = [](const Optimizer::IterationReport&) { return !Interrupted(); };
  // The rule schedules the full solves; --solve-every replaces it with a
  // period (and adds one to it with --incremental).
  options.solve_every = PeriodicSolves(args);
  options.incremental.enabled = args.incremental;
  options.incremental.window_poses = args.window_poses;
  options.keep_problem = !args.rebuild;
  options.pipeline = !args.one_thread;
  options.poses_from_filter = !args.chain_odometry;
  options.merge.enabled = args.merge_landmarks;
  options.merge.significance = args.merge_significance;
  options.merge.gating_radius = args.merge_radius;
  options.merge.descriptor_tolerance = args.merge_descriptor_tolerance;
  options.association_every = args.association_every;
  options.reassociation.enabled = args.reassociate;
  options.reassociation.islands.enabled = args.reassociate_islands;
  options.reassociation.split.enabled = args.split_landmarks;
  options.reassociation.residual_significance = args.reassociate_significance;
  options.reassociation.gating_radius = args.reassociate_radius;
  options.reassociation.gates = options.frontend.gates;  // One set of gates for both.
  options.reassociation.visibility.enabled = args.visibility_range > 0;
  options.reassociation.visibility.max_range =
      args.visibility_range > 0 ? args.visibility_range : 1.0;
  options.reassociation.visibility.field_of_view = args.visibility_fov_deg * kPi / 180.0;
  options.reassociation.visibility.detection_probability = args.detection_probability;
  if (Status s = options.Validate(); !s.ok()) return s;
  return options;
}

// Feeds every record to `slam` with a progress display; the motion steps.
Result<int> Process(const RunArgs& args, const SensorLog& log, OnlineSlam* slam) {
  const Status interrupted = Status::Cancelled("interrupted; no output written");
  Progress progress(args.quiet);
  int steps = 0;  // Motion records the graph has taken.
  const Status s = slam->Run(log, [&](std::size_t done, std::size_t total) {
    const LogRecord& r = log.records[done - 1];
    if (std::holds_alternative<OdometryRecord>(r) || std::holds_alternative<VelocityRecord>(r)) {
      ++steps;
    }
    if (Interrupted()) return false;
    progress.Update(done, total, steps);
    return true;
  });
  if (Interrupted()) return interrupted;
  if (!s.ok()) return Status(s.code(), args.log + ": " + s.message());
  return steps;
}

// The graph's landmark covariances (one Ceres Covariance over all of them;
// none with --no-covariances or when it fails, with a note).
std::vector<Eigen::MatrixXd> LandmarkCovariances(const RunArgs& args,
                                                 const std::map<int, Eigen::Vector2d>& landmarks,
                                                 OnlineSlam* slam,
                                                 double* seconds) {
  std::vector<Key> keys;
  keys.reserve(landmarks.size());
  for (const auto& [id, p] : landmarks) keys.push_back(slam->landmark_id_offset() + id);
  *seconds = 0.0;
  if (args.no_covariances || keys.empty()) return {};
  const auto start = std::chrono::steady_clock::now();
  auto c = slam->mutable_mapper().Marginals(keys);
  *seconds = Seconds(start);
  if (c.ok()) return std::move(c).value();
  Console("run", args.quiet).Note(c.status().message());
  return {};
}

// The output files, in the order RunOnline opens them.
constexpr const char* kOutputs[] = {"ekf_trajectory.tum",
                                    "graph_trajectory.tum",
                                    "odometry.tum",
                                    "ekf_map.txt",
                                    "graph_map.txt",
                                    "graph.g2o",
                                    "solves.csv",
                                    "series.csv",
                                    "associations.csv",
                                    "summary.json"};
enum Output {
  kEkfTum,
  kGraphTum,
  kOdometryTum,
  kEkfMap,
  kGraphMap,
  kGraphG2o,
  kSolves,
  kSeries,
  kAssociations
};

// What the filter did with one observation, in a word.
const char* FilterDecision(const EkfFrontEnd::Decision& d) {
  if (d.ignored) return "ignored";
  if (d.capped) return "capped";
  if (d.ambiguous) return "ambiguous";
  if (d.landmark_id < 0) return "none";
  return d.created ? "new" : "matched";
}

// Both sets of decisions side by side, one row per observation: the
// filter's at decision time and where the observation ended in its map (a
// confirmed landmark) and in the graph's.
void WriteAssociations(const OnlineSlam& slam, std::ostream& out) {
  out << "scan,time_s,observation,true_id,ekf_decision,ekf_landmark,graph_landmark\n";
  // The filter's final assignments come in the same order: every decision
  // of every scan.
  const std::vector<AssignedObservation> filter = FrontEndAssignments(slam.frontend());
  const auto& scans = slam.frontend().scans();
  std::size_t k = 0;
  for (const auto& a : slam.GraphAssignments()) {
    const auto& scan = scans[static_cast<std::size_t>(a.scan)];
    const auto& d = scan.decisions[static_cast<std::size_t>(a.observation)];
    out << a.scan << ',' << FormatDouble(scan.time_s) << ',' << a.observation << ',' << a.true_id
        << ',' << FilterDecision(d) << ',';
    if (const auto& landmark = filter[k++].landmark) out << *landmark;
    out << ',';
    if (a.landmark) out << *a.landmark;
    out << '\n';
  }
}

Status WriteEstimates(const RunArgs& args,
                      const OnlineSlam& slam,
                      const std::map<int, Eigen::Vector2d>& graph_landmarks,
                      const std::vector<Eigen::MatrixXd>& landmark_covariances,
                      const std::vector<std::ostream*>& files) {
  std::vector<TimedPose> ekf_poses;
  ekf_poses.reserve(slam.frontend().trajectory().size());
  for (const auto& e : slam.frontend().trajectory()) {
    ekf_poses.push_back(ToTimedPose(e.time_s, e.pose));
  }
  *files[kEkfTum] << "# timestamp tx ty tz qx qy qz qw (fullslam run: EKF "
                  << args.frontend.association << ")\n";
  WriteTum(ekf_poses, *files[kEkfTum]);
  *files[kGraphTum] << "# timestamp tx ty tz qx qy qz qw (fullslam run: graph)\n";
  WriteTum(slam.GraphTrajectory(), *files[kGraphTum]);
  *files[kOdometryTum] << "# timestamp tx ty tz qx qy qz qw (fullslam run: odometry only)\n";
  WriteTum(slam.DeadReckoning(), *files[kOdometryTum]);
  WriteEkfMap(slam.frontend(), *files[kEkfMap]);
  std::ostream& map = *files[kGraphMap];
  map << "# id x y cov_xx cov_xy cov_yy (graph; covariances empty with --no-covariances)\n";
  std::size_t k = 0;
  for (const auto& [id, p] : graph_landmarks) {
    map << id << ' ' << FormatDouble(p.x()) << ' ' << FormatDouble(p.y());
    if (k < landmark_covariances.size()) {
      const Eigen::MatrixXd& c = landmark_covariances[k];
      map << ' ' << FormatDouble(c(0, 0)) << ' ' << FormatDouble(c(0, 1)) << ' '
          << FormatDouble(c(1, 1));
    }
    map << '\n';
    ++k;
  }
  if (Status s = WriteG2o(DocumentFromGraph(slam.mapper().graph()), *files[kGraphG2o]); !s.ok()) {
    return s;
  }
  std::ostream& solves = *files[kSolves];
  solves << "step,log_time_s,poses,landmarks,factors,iterations,solve_time_s,total_time_s,"
            "initial_chi2,final_chi2\n";
  for (const auto& s : slam.solves()) {
    solves << s.step << ',' << FormatDouble(s.log_time_s) << ',' << s.poses << ',' << s.landmarks
           << ',' << s.factors << ',' << s.summary.iterations << ','
           << FormatDouble(s.summary.solve_time_s) << ',' << FormatDouble(s.summary.time_s) << ','
           << FormatDouble(s.summary.initial_chi2) << ',' << FormatDouble(s.summary.final_chi2)
           << '\n';
  }
  WriteAssociations(slam, *files[kAssociations]);
  return Status::Ok();
}

// Sets every key of `patch` in `j`, one level into objects (so that
// j["ekf"] keeps its other keys).
void SetKeys(const nlohmann::json& patch, nlohmann::json* j) {
  for (auto it = patch.begin(); it != patch.end(); ++it) {
    if (it->is_object() && (*j)[it.key()].is_object()) {
      for (auto inner = it->begin(); inner != it->end(); ++inner) {
        (*j)[it.key()][inner.key()] = *inner;
      }
    } else {
      (*j)[it.key()] = *it;
    }
  }
}

// What a run's timing and size come to, for summary.json and the last line.
struct RunTotals {
  int steps = 0;
  double run_s = 0.0, covariance_s = 0.0, solve_total_s = 0.0, log_duration_s = 0.0;
  // Landmark merging over every pass (merge_s is not in solve_total_s:
  // Mapper runs each pass after its solve's summary is made).
  std::size_t merge_tested = 0, merges = 0, merges_refused_covisible = 0,
              merges_refused_descriptor = 0, merges_refused_chi2 = 0, merges_refused_by_bound = 0;
  double merge_s = 0.0, merge_covariance_s = 0.0;
};

// Sums the merge passes of every solve into `totals`.
void AddMergeTotals(const OnlineSlam& slam, RunTotals* totals) {
  for (const auto& s : slam.solves()) {
    totals->merge_tested += s.merge.tested;
    totals->merges += s.merge.merged;
    totals->merges_refused_covisible += s.merge.refused_covisible;
    totals->merges_refused_descriptor += s.merge.refused_descriptor;
    totals->merges_refused_chi2 += s.merge.refused_chi2;
    totals->merges_refused_by_bound += s.merge.refused_by_bound;
    totals->merge_s += s.merge.time_s;
    totals->merge_covariance_s += s.merge.covariance_time_s;
  }
}

// Merges whose two front-end landmarks were created by observations of the
// same true landmark (right) or of two different ones (wrong), where the log
// gives true ids; for evaluation only.
std::pair<std::size_t, std::size_t> MergesAgainstTruth(const OnlineSlam& slam) {
  std::map<Key, int> true_id;
  for (const auto& l : slam.frontend().landmarks()) {
    if (l.true_id >= 0) true_id[slam.landmark_id_offset() + static_cast<Key>(l.id)] = l.true_id;
  }
  std::size_t right = 0, wrong = 0;
  for (const auto& m : slam.mapper().merges()) {
    const auto a = true_id.find(m.kept), b = true_id.find(m.removed);
    if (m.undone || a == true_id.end() || b == true_id.end()) continue;
    (a->second == b->second ? right : wrong) += 1;
  }
  return {right, wrong};
}

nlohmann::json MergeJson(const RunArgs& args, const OnlineSlam& slam, const RunTotals& totals) {
  std::size_t undone = 0;
  for (const auto& m : slam.mapper().merges()) undone += m.undone ? 1 : 0;
  const auto [right, wrong] = MergesAgainstTruth(slam);
  double min_refused_d2 = std::numeric_limits<double>::infinity();
  for (const auto& s : slam.solves())
    min_refused_d2 = std::min(min_refused_d2, s.merge.min_refused_d2);
  return {{"enabled", args.merge_landmarks},
          {"significance", args.merge_significance},
          {"gating_radius", args.merge_radius},
          {"descriptor_tolerance", args.merge_descriptor_tolerance},
          {"passes", slam.mapper().merge_passes().size()},
          {"tested", totals.merge_tested},
          {"merged", totals.merges},
          {"merged_same_true_landmark", right},
          {"merged_different_true_landmarks", wrong},
          {"min_refused_d2",
           std::isfinite(min_refused_d2) ? nlohmann::json(min_refused_d2) : nlohmann::json()},
          {"undone", undone},
          {"refused_covisible", totals.merges_refused_covisible},
          {"refused_descriptor", totals.merges_refused_descriptor},
          {"refused_chi2", totals.merges_refused_chi2},
          {"refused_by_bound", totals.merges_refused_by_bound},
          {"time_s", totals.merge_s},
          {"covariance_time_s", totals.merge_covariance_s},
          {"time_per_solve_time",
           totals.solve_total_s > 0 ? totals.merge_s / totals.solve_total_s : 0.0}};
}

// The re-association passes of every solve, summed.
nlohmann::json ReassociationJson(const RunArgs& args, const OnlineSlam& slam) {
  SightingReassociation::Summary t;
  for (const auto& p : slam.reassociation().passes()) {
    t.flagged += p.flagged;
    t.reconsidered += p.reconsidered;
    t.scans += p.scans;
    t.kept += p.kept;
    t.moved += p.moved;
    t.new_landmarks += p.new_landmarks;
    t.switched_off += p.switched_off;
    t.restored += p.restored;
    t.covariance_time_s += p.covariance_time_s;
    t.time_s += p.time_s;
    t.refused_by_visibility += p.refused_by_visibility;
    t.settled += p.settled;
    t.islands = std::max(t.islands, p.islands);
    t.islands_tested += p.islands_tested;
    t.islands_reassociated += p.islands_reassociated;
    t.island_sightings_moved += p.island_sightings_moved;
    t.split_candidates = std::max(t.split_candidates, p.split_candidates);
    t.splits += p.splits;
    t.splits_onto_existing += p.splits_onto_existing;
    t.split_sightings_moved += p.split_sightings_moved;
    t.dropped_adopted += p.dropped_adopted;
    t.split_examined += p.split_examined;
    t.adoptions_revoked += p.adoptions_revoked;
  }
  const std::size_t refused_by_visibility = t.refused_by_visibility;
  std::size_t off = 0;
  for (const auto& a : slam.GraphAssignments()) off += a.landmark ? 0 : 1;
  double solve_s = 0.0;
  for (const auto& s : slam.solves()) solve_s += s.summary.time_s;
  return {{"enabled", args.reassociate},
          {"residual_significance", args.reassociate_significance},
          {"gating_radius", args.reassociate_radius},
          {"visibility",
           {{"enabled", args.visibility_range > 0},
            {"max_range", args.visibility_range},
            {"field_of_view_deg", args.visibility_fov_deg},
            {"detection_probability", args.detection_probability},
            {"refused", refused_by_visibility}}},
          {"passes", slam.reassociation().passes().size()},
          {"every", args.association_every},
          {"flagged", t.flagged},
          {"settled", t.settled},
          {"reconsidered", t.reconsidered},
          {"scans", t.scans},
          {"kept", t.kept},
          {"moved", t.moved},
          {"new_landmarks", t.new_landmarks},
          {"switched_off", t.switched_off},
          {"restored", t.restored},
          {"islands",
           {{"enabled", args.reassociate_islands},
            {"found_most", t.islands},
            {"tested", t.islands_tested},
            {"reassociated", t.islands_reassociated},
            {"sightings_moved", t.island_sightings_moved}}},
          {"split",
           {{"enabled", args.split_landmarks},
            {"candidates_most", t.split_candidates},
            {"splits", t.splits},
            {"onto_existing", t.splits_onto_existing},
            {"sightings_moved", t.split_sightings_moved},
            {"dropped_adopted", t.dropped_adopted},
            {"adoptions_revoked", t.adoptions_revoked},
            {"examined", t.split_examined}}},
          {"observations_unassigned_at_end", off},
          {"time_s", t.time_s},
          {"covariance_time_s", t.covariance_time_s},
          {"time_per_solve_time", solve_s > 0 ? t.time_s / solve_s : 0.0}};
}

nlohmann::json Summary(const RunArgs& args,
                       const OnlineSlam& slam,
                       const OnlineRunEvaluation& evaluation,
                       const RunTotals& totals) {
  const auto& last = slam.solves().back();
  nlohmann::json j;
  j["log"] = args.log;
  j["association"] = args.frontend.association;
  j["config"] = {{"solve_every", PeriodicSolves(args)},
                 {"incremental", args.incremental},
                 {"window_poses", args.window_poses},
                 {"association", args.frontend.association},
                 {"fej", args.frontend.fej},
                 {"gate", args.frontend.gate},
                 {"new_gate", args.frontend.new_gate},
                 {"unmapped_density", args.frontend.unmapped_density},
                 {"mutual_exclusion", args.frontend.mutual_exclusion},
                 {"robust", args.robust.empty() ? "none" : args.robust},
                 {"confirm", args.frontend.confirm},
                 {"solver", args.solver},
                 {"linear_solver", args.linear_solver},
                 {"max_iterations", args.max_iterations},
                 {"keep_problem", !args.rebuild},
                 {"pipeline", !args.one_thread},
                 {"poses_from_filter", !args.chain_odometry},
                 {"back_end_passes", args.back_end_passes},
                 {"merge_landmarks", args.merge_landmarks},
                 {"reassociate", args.reassociate}};
  j["ekf"] = EkfSummary(slam.frontend(), evaluation.ekf);
  j["graph"] = {{"landmarks", slam.GraphLandmarks().size()},
                {"poses", slam.GraphTrajectory().size()},
                {"factors", slam.mapper().graph().factors().size()},
                {"final_chi2", last.summary.final_chi2},
                {"landmark_covariance_time_s", totals.covariance_s}};
  // ATE at the graph's pose times, map errors (slam/run_evaluation.h).
  SetKeys(nlohmann::json::parse(evaluation.ToJson()), &j);
  j["merge"] = MergeJson(args, slam, totals);
  j["reassociation"] = ReassociationJson(args, slam);
  j["solves"] = slam.solves().size();
  j["solve_time_s"] = {
      {"total", totals.solve_total_s}, {"last", last.summary.time_s}, {"last_poses", last.poses}};
  j["window_updates"] = {{"count", slam.window_updates().count},
                         {"time_s", slam.window_updates().time_s}};
  j["steps"] = totals.steps;
  j["run_time_s"] = totals.run_s;
  j["log_duration_s"] = totals.log_duration_s;
  j["realtime_factor"] = totals.run_s > 0 ? totals.log_duration_s / totals.run_s : 0.0;
  return j;
}

void PrintSummary(const Console& console,
                  const RunArgs& args,
                  const OnlineSlam& slam,
                  const OnlineRunEvaluation& e,
                  const RunTotals& totals) {
  auto show = [](const std::optional<ErrorStats>& a) {
    return a ? std::to_string(a->rmse) : std::string("n/a");
  };
  // The plain RMSE, and against GPS the robust one beside (metrics.h).
  auto show_ate = [](const std::optional<AteStats>& a) {
    if (!a) return std::string("n/a");
    if (!a->robust) return std::to_string(a->rmse);
    return std::to_string(a->rmse) + " (robust " + std::to_string(a->robust->kept.rmse) + ", " +
           std::to_string(a->robust->rejected) + " of " + std::to_string(a->count) + " rejected)";
  };
  const auto& last = slam.solves().back();
  const int solve_every = PeriodicSolves(args);
  std::string schedule = "solve every " + std::to_string(solve_every);
  std::string windows;
  if (args.incremental) {
    schedule = solve_every > 0 ? "incremental, " + schedule : "incremental";
    char text[96];
    std::snprintf(text,
                  sizeof text,
                  ", %zu window updates in %.3f s",
                  slam.window_updates().count,
                  slam.window_updates().time_s);
    windows = text;
  }
  console.Result(
      "run (%s, %s): %d steps, %zu scans in %.3f s (%.0fx real time); "
      "%zu solves, %.3f s solving (last %.3f s at %zu poses)%s\n"
      "  ATE vs %s [m]: graph %s, EKF %s, odometry %s; landmarks: graph %zu, EKF %d; map error "
      "[m]: graph %s, EKF %s -> %s",
      args.frontend.association.c_str(),
      schedule.c_str(),
      totals.steps,
      slam.frontend().scans().size(),
      totals.run_s,
      totals.run_s > 0 ? totals.log_duration_s / totals.run_s : 0.0,
      slam.solves().size(),
      totals.solve_total_s,
      last.summary.time_s,
      last.poses,
      windows.c_str(),
      e.ate_reference.empty() ? "nothing" : e.ate_reference.c_str(),
      show_ate(e.graph_ate).c_str(),
      show_ate(e.ekf_ate).c_str(),
      show_ate(e.odometry_ate).c_str(),
      slam.GraphLandmarks().size(),
      slam.frontend().num_confirmed(),
      show(e.graph_map.by_identity).c_str(),
      show(e.ekf_map.by_identity).c_str(),
      args.output_dir.c_str());
  if (args.merge_landmarks) {
    console.Result("  merging: %zu landmark pairs tested, %zu merged, %.3f s beside %.3f s solving",
                   totals.merge_tested,
                   totals.merges,
                   totals.merge_s,
                   totals.solve_total_s);
  }
  const auto score = [](const std::optional<AssociationScore>& a) {
    if (!a) return std::string("n/a");
    char text[64];
    std::snprintf(text, sizeof text, "precision %.3f, recall %.3f", a->precision, a->recall);
    return std::string(text);
  };
  if (e.graph_association || e.ekf_association) {
    console.Result(
        "  association: graph %s; EKF %s; map error over every landmark [m]: graph %s, "
        "EKF %s",
        score(e.graph_association).c_str(),
        score(e.ekf_association).c_str(),
        show(e.graph_map.all).c_str(),
        show(e.ekf_map.all).c_str());
  }
  if (args.reassociate) {
    std::size_t moved = 0, made = 0, off = 0;
    double t = 0.0;
    for (const auto& p : slam.reassociation().passes()) {
      moved += p.moved;
      made += p.new_landmarks;
      off += p.switched_off;
      t += p.time_s;
    }
    console.Result(
        "  re-association: %zu sightings moved, %zu new landmarks, %zu switched off, "
        "%.3f s beside %.3f s solving",
        moved,
        made,
        off,
        t,
        totals.solve_total_s);
  }
}

double LogDuration(const SensorLog& log) {
  double log_start = log.start_time_s.value_or(0.0), log_end = log_start;
  for (const auto& r : log.records) {
    std::visit([&](const auto& rec) { log_end = std::max(log_end, rec.time_s); }, r);
  }
  return log_end - log_start;
}

// What a run reports into: its arguments, start time and open outputs.
struct RunContext {
  const RunArgs& args;
  std::chrono::steady_clock::time_point start;
  OutputFolder* out;
  std::vector<std::ostream*> files;  // In the order of kOutputs.
};

// The outputs of a finished run: files, summary.json (with the calibration
// block when given), the commit and the result lines.
int Report(const RunContext& context,
           OnlineSlam* finished,
           const SensorLog& log,
           RunTotals totals,
           RunCalibration* calibration) {
  const RunArgs& args = context.args;
  const std::vector<std::ostream*>& files = context.files;
  const Console console("run", args.quiet);
  OnlineSlam& slam = *finished;
  for (const std::string& note : slam.frontend().notes()) console.Note(note);  // Per-scan limits.
  const std::map<int, Eigen::Vector2d> graph_landmarks = slam.GraphLandmarks();
  const std::vector<Eigen::MatrixXd> covariances =
      LandmarkCovariances(args, graph_landmarks, &slam, &totals.covariance_s);
  if (Status s = WriteEstimates(args, slam, graph_landmarks, covariances, files); !s.ok()) {
    return console.Error(s);
  }
  const OnlineRunEvaluation evaluation = EvaluateOnlineRun(slam, log);
  WriteNeesSeries(evaluation.ekf, *files[kSeries]);
  for (const auto& s : slam.solves()) totals.solve_total_s += s.summary.time_s;
  AddMergeTotals(slam, &totals);
  totals.log_duration_s = LogDuration(log);
  nlohmann::json j = Summary(args, slam, evaluation, totals);
  j["config"]["calibrate_noise"] = calibration != nullptr;
  if (calibration != nullptr) j["calibration"] = calibration->ToJson();
  j["time_s"] = Seconds(context.start);
  WriteJson(j, *files.back());
  if (Status s = context.out->Commit(); !s.ok()) return console.Error(s);
  if (calibration != nullptr) {
    if (Status s = calibration->Commit(); !s.ok()) return console.Error(s);
  }
  PrintSummary(console, args, slam, evaluation, totals);
  if (calibration != nullptr) calibration->Print(console);
  return kExitOk;
}

// --calibrate-noise: calibrates from the first run's graph, runs again on
// the calibrated log and reports that run.
int RunCalibrated(const RunContext& context,
                  const OnlineSlam::Options& options,
                  const OnlineSlam& first,
                  const SensorLog& log,
                  double first_run_s,
                  RunCalibration* calibration) {
  const RunArgs& args = context.args;
  const Console console("run", args.quiet);
  console.Progress("calibrating the noise from the graph's residuals");
  auto calibrated = calibration->Calibrate(first, log, options, first_run_s);
  if (!calibrated.ok()) return console.Error(calibrated.status());
  if (Interrupted()) return console.Error(Status::Cancelled("interrupted; no output written"));
  console.Progress("running again with the calibrated noise");
  OnlineSlam second(*calibrated, options);
  RunTotals totals;
  const auto run_start = std::chrono::steady_clock::now();
  auto steps = Process(args, *calibrated, &second);
  if (!steps.ok()) return console.Error(steps.status());
  totals.steps = *steps;
  totals.run_s = Seconds(run_start);
  calibration->RecordAfter(second, *calibrated, totals.run_s);
  console.Progress("running the filter on the first run's decisions with each noise");
  calibration->RecordFixedDecisions(first, log, *calibrated, options.frontend);
  if (Interrupted()) return console.Error(Status::Cancelled("interrupted; no output written"));
  return Report(context, &second, *calibrated, totals, calibration);
}

// The back-end passes by default: all four where the front end associates
// (nn, jcbb) and none with known ids or --no-back-end-association; any of
// the four flags picks exactly the passes it names.
Status ResolveBackEndPasses(RunArgs* args) {
  if (args->no_back_end_association && args->passes_chosen) {
    return Status::InvalidArgument(
        "--no-back-end-association keeps every back-end pass off: drop it or drop "
        "--merge-landmarks, --reassociate, --reassociate-islands and --split-landmarks");
  }
  if (args->passes_chosen || args->no_back_end_association) {
    args->back_end_passes = args->passes_chosen ? "chosen" : "off";
    return Status::Ok();
  }
  if (args->front_end != "landmarks" || args->frontend.association == "known") {
    args->back_end_passes = "none";
    return Status::Ok();
  }
  args->merge_landmarks = args->reassociate = true;
  args->reassociate_islands = args->split_landmarks = true;
  return Status::Ok();
}

int RunOnline(RunArgs args) {
  if (Status s = ResolveBackEndPasses(&args); !s.ok()) {
    return Console("run", args.quiet).UsageError(s);
  }
  if (args.reassociate_islands && !args.reassociate) {
    return Console("run", args.quiet)
        .UsageError(Status::InvalidArgument(
            "--reassociate-islands is a step of the re-association pass: add --reassociate (naming "
            "a pass runs only the passes named; the default runs all four)"));
  }
  if (args.split_landmarks && !args.reassociate) {
    return Console("run", args.quiet)
        .UsageError(Status::InvalidArgument(
            "--split-landmarks is a step of the re-association pass: add --reassociate (naming a "
            "pass runs only the passes named; the default runs all four)"));
  }
  if (args.front_end == "scan-matching") {
    if (args.merge_landmarks || args.reassociate) {
      return Console("run", args.quiet)
          .UsageError(Status::InvalidArgument(
              "--front-end scan-matching has no landmarks: --merge-landmarks and --reassociate "
              "are for --front-end landmarks"));
    }
    if (args.incremental_given || args.window_poses_given) {
      return Console("run", args.quiet)
          .UsageError(Status::InvalidArgument(
              "--incremental is for --front-end landmarks: the scan-matching front end solves "
              "on its own schedule (every --solve-every keyframes and after each loop)"));
    }
    LaserRunArgs laser = args.laser;
    laser.log = args.log;
    laser.output_dir = args.output_dir;
    laser.quiet = args.quiet;
    laser.loop_closures = !args.no_loop_closures;
    laser.max_iterations = args.max_iterations;
    laser.calibration = args.calibration;
    return RunLaserSlam(laser);
  }
  const auto start = std::chrono::steady_clock::now();
  const Console console("run", args.quiet);
  if (args.window_poses_given && !args.incremental) {
    return console.UsageError(Status::InvalidArgument(
        "--window-poses is for the incremental schedule: drop --solve-every or add "
        "--incremental"));
  }
  if (args.incremental && args.rebuild) {
    // A rebuilt problem has no window to solve: every update would be full.
    return console.UsageError(Status::InvalidArgument(
        args.incremental_given
            ? "--incremental needs the kept problem: drop --rebuild (with it every update is a "
              "full solve)"
            : "--rebuild needs a periodic schedule (--solve-every K): the default schedule "
              "updates the kept problem before every pose"));
  }
  EnableGracefulStop();
  auto options = SlamOptions(args);
  if (!options.ok()) return console.UsageError(options.status());
  ProtectInputFile(args.log);  // No output may replace it (io/atomic_file.h).
  OutputFolder out;
  if (Status s = out.Create(args.output_dir); !s.ok()) return console.Error(s);
  std::vector<std::ostream*> files;
  for (const char* name : kOutputs) {
    auto file = out.Open(name);
    if (!file.ok()) return console.Error(file.status());
    files.push_back(*file);
  }
  RunCalibration calibration(args.calibration);
  if (Status s = calibration.OpenOutput(args.log); !s.ok()) return console.ErrorOrUsage(s);
  auto log = ReadSensorLogFile(args.log);
  if (!log.ok()) return console.Error(log.status());
  if (Status s = CheckHasObservations(*log, args.log); !s.ok()) return console.Error(s);
  if (Status s = WriteTruth(*log, &out); !s.ok()) return console.Error(s);

  OnlineSlam slam(*log, *options);
  RunTotals totals;
  const auto run_start = std::chrono::steady_clock::now();
  auto steps = Process(args, *log, &slam);
  if (!steps.ok()) return console.Error(steps.status());
  totals.steps = *steps;
  totals.run_s = Seconds(run_start);
  const RunContext context{args, start, &out, files};
  if (args.calibration.enabled) {
    return RunCalibrated(context, *options, slam, *log, totals.run_s, &calibration);
  }
  return Report(context, &slam, *log, totals, nullptr);
}

}  // namespace

void AddRunCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<RunArgs>();
  CLI::App* cmd = app->add_subcommand(
      "run",
      "Online full SLAM: EKF front end, pose-landmark graph updated before every pose (or "
      "solved every K steps)");
  cmd->add_option("log", args->log, "Sensor log (fullslam format)")->required();
  cmd->add_option("-o,--output", args->output_dir, "Output folder")->required();
  CLI::Option* solve_every =
      cmd->add_option("--solve-every",
                      args->solve_every,
                      "Solve the graph in full every K motion steps instead of the incremental "
                      "schedule (0: at the end only; with --incremental as well, both)")
          ->check(Integer(0, 1e9));
  cmd->add_flag("--incremental",
                args->incremental_given,
                "Update the graph before every new pose even with --solve-every (the default "
                "without it): a solve of the newest poses and the landmarks first seen from "
                "them, in full when the data disagrees with that window or the graph changed "
                "(docs/design.md, incremental solving)");
  CLI::Option* window_poses =
      cmd->add_option("--window-poses",
                      args->window_poses,
                      "The newest poses an incremental update's window solve moves")
          ->check(Integer(1, 1e6))
          ->capture_default_str();
  cmd->add_option("--front-end",
                  args->front_end,
                  "landmarks: the EKF front end and a pose-landmark graph (a log of observations); "
                  "scan-matching: raw LASER scans matched into a pose graph with loop closures")
      ->check(CLI::IsMember({"landmarks", "scan-matching"}))
      ->capture_default_str();
  cmd->add_flag("--no-loop-closures",
                args->no_loop_closures,
                "scan-matching: no loop-closure search (scan-to-map matching only)");
  cmd->add_option("--local-map",
                  args->laser.local_map_keyframes,
                  "scan-matching: keyframes in the local map each new scan is matched against")
      ->check(Integer(1, 1000))
      ->capture_default_str();
  cmd->add_option("--loop-search-every",
                  args->laser.loop_search_every,
                  "scan-matching: keyframes between loop-closure searches")
      ->check(Integer(1, 1e9))
      ->capture_default_str();
  cmd->add_option("--loop-min-score",
                  args->laser.loop_min_score,
                  "scan-matching: fraction of a scan's points a loop match must explain")
      ->check(InRange(0, 1))
      ->capture_default_str();
  cmd->add_option("--odometry-gate",
                  args->laser.odometry_gate_probability,
                  "scan-matching: a scan-to-map match whose translation differs from the "
                  "odometry's beyond this chi-square probability is not used (1: no test)")
      ->check(InRange(1e-12, 1))
      ->capture_default_str();
  cmd->add_option("--override-gain",
                  args->laser.override_gain,
                  "scan-matching: where every match fails (the odometry gate or the score), the "
                  "better one is used when it explains this much more of the scan than the "
                  "odometry's pose (1: never)")
      ->check(InRange(0, 1))
      ->capture_default_str();
  cmd->add_flag("--icp-first",
                args->laser.icp_first,
                "scan-matching: the correlative search only where ICP fails or is refused (by "
                "default every keyframe gets both and keeps the better-scoring match)");
  cmd->add_flag("--no-refused-heading",
                args->laser.no_refused_heading,
                "scan-matching: a match refused by the odometry gate gives no factor (by default "
                "its heading enters, informative in rotation only)");
  cmd->add_option("--loop-consistency",
                  args->laser.loop_consistency_window,
                  "scan-matching: a verified loop enters the graph only with a consistent partner "
                  "loop whose ends are within this many keyframes of its own (0: off)")
      ->check(Integer(0, 1e6))
      ->capture_default_str();
  AddFrontEndFlags(cmd, &args->frontend);
  cmd->add_option("--robust",
                  args->robust,
                  "Kernel on the graph's range-bearing factors: huber, cauchy, soft_l1, arctan "
                  "or tukey, with a scale (default 1); none by default")
      ->check(RobustLossSpec());
  AddSolverFlags(cmd,
                 &args->solver,
                 &args->linear_solver,
                 &args->max_iterations,
                 "Most solver iterations per solve");
  cmd->add_flag(
      "--rebuild", args->rebuild, "Build the Ceres problem anew for every solve (to compare)");
  cmd->add_flag("--chain-odometry",
                args->chain_odometry,
                "Start each new graph pose at the odometry chained off the newest estimate (by "
                "default: at the newest estimate composed with the filter's motion since it, its "
                "corrections included)");
  cmd->add_flag("--one-thread",
                args->one_thread,
                "Run the front end and the graph on one thread (by default the front end runs "
                "ahead on a second one; the results are the same)");
  cmd->add_flag("--no-covariances", args->no_covariances, "Skip the graph's landmark covariances");
  cmd->add_flag("--no-back-end-association",
                args->no_back_end_association,
                "Keep the graph on the front end's decisions: none of the four back-end passes "
                "below (by default all four run with --association nn or jcbb; naming any of "
                "them runs exactly those named)");
  std::vector<CLI::Option*> passes;
  passes.push_back(cmd->add_flag(
      "--merge-landmarks",
      args->merge_landmarks,
      "After every solve, merge graph landmarks that are one object (chi-square test on "
      "their joint marginal, never sighted in one scan, descriptors agree)"));
  cmd->add_option("--merge-significance",
                  args->merge_significance,
                  "Significance of the merge test's chi-square(2) bound (smaller merges more)")
      ->check(Probability())
      ->capture_default_str();
  cmd->add_option("--merge-radius",
                  args->merge_radius,
                  "Most distance [m] between two landmarks to test them for a merge")
      ->check(Above(0))
      ->capture_default_str();
  passes.push_back(
      cmd->add_flag("--reassociate",
                    args->reassociate,
                    "After every solve, re-associate the sightings whose residual fails its "
                    "chi-square test: JCBB per scan on the graph's joint marginals (another "
                    "landmark, a new one, or switched off)"));
  passes.push_back(
      cmd->add_flag("--reassociate-islands",
                    args->reassociate_islands,
                    "With --reassociate: match each stretch of scans that the odometry ties only "
                    "loosely to the rest (a long blind gap) as a whole against the map outside it, "
                    "and move its sightings when that explains more of its landmarks"));
  passes.push_back(
      cmd->add_flag("--split-landmarks",
                    args->split_landmarks,
                    "With --reassociate: split a landmark in two where observations the filter "
                    "dropped pair with its sightings in the same scans (two objects the filter "
                    "blended) and the two centres are clearly apart; the dropped observations get "
                    "sightings"));
  cmd->add_option("--reassociate-significance",
                  args->reassociate_significance,
                  "Significance of a sighting's residual test (larger examines more)")
      ->check(Probability())
      ->capture_default_str();
  cmd->add_option("--reassociate-radius",
                  args->reassociate_radius,
                  "Most distance [m] from a sighting's point to a candidate landmark")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option("--association-every",
                  args->association_every,
                  "Run the merge and re-association passes after every N-th periodic solve (and "
                  "the final ones): each pass costs a factorisation")
      ->check(Integer(1, 1e9))
      ->capture_default_str();
  cmd->add_option("--visibility-range",
                  args->visibility_range,
                  "Re-association's visibility test (negative information): the sensor's range "
                  "[m]; a candidate landmark inside it and the field of view from nearby scans "
                  "but never sighted there is refused (0: off)")
      ->check(AtLeast(0))
      ->capture_default_str();
  cmd->add_option("--visibility-fov",
                  args->visibility_fov_deg,
                  "The sensor's field of view for the visibility test, full width [deg]")
      ->check(InRange(1e-6, 360))
      ->capture_default_str();
  cmd->add_option("--detection-probability",
                  args->detection_probability,
                  "Chance a visible landmark is detected, for the visibility test")
      ->check(Probability())
      ->capture_default_str();
  cmd->add_option("--merge-descriptor-tolerance",
                  args->merge_descriptor_tolerance,
                  "Most difference of two landmarks' mean descriptors for them to merge")
      ->check(Above(0))
      ->capture_default_str();
  AddCalibrationFlags(cmd, &args->calibration);
  AddQuietFlag(cmd, &args->quiet);
  cmd->callback([run, args, solve_every, window_poses, passes] {
    args->solve_every_given = solve_every->count() > 0;
    args->passes_chosen = std::any_of(
        passes.begin(), passes.end(), [](const CLI::Option* o) { return o->count() > 0; });
    args->incremental = args->incremental_given || !args->solve_every_given;
    args->window_poses_given = window_poses->count() > 0;
    *run = [args] { return RunOnline(*args); };
  });
}

}  // namespace fullslam::tools
