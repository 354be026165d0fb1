#include "fullslam/laser_run.h"

#include <chrono>
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "fullslam/cli.h"
#include "fullslam/eval/metrics.h"
#include "fullslam/eval/run_metrics.h"
#include "fullslam/eval/scan_consistency.h"
#include "fullslam/eval/trajectory_file.h"
#include "fullslam/interrupt.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/io/sensor_log.h"
#include "fullslam/report/occupancy_grid.h"
#include "fullslam/run_outputs.h"
#include "fullslam/slam/laser_slam.h"

namespace fullslam::tools {
namespace {

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

std::vector<TimedPosition> Positions(const std::vector<TimedPose>& poses) {
  std::vector<TimedPosition> out;
  out.reserve(poses.size());
  for (const auto& p : poses) out.push_back({p.time_s, p.translation});
  return out;
}

// ATE (AteAgainstLog) and the RPE between consecutive keyframes against
// the log's reference; null where there is none.
nlohmann::json Accuracy(const std::vector<TimedPose>& trajectory, const SensorLog& log) {
  nlohmann::json j;
  const auto ate = AteAgainstLog(Positions(trajectory), log);
  j["ate_rmse"] = ate ? nlohmann::json(ate->rmse) : nlohmann::json();
  j["ate"] = ate ? nlohmann::json::parse(ate->ToJson()) : nlohmann::json();
  j["rpe"] = nlohmann::json();
  const std::vector<TimedPose> reference = ReferencePoses(log);
  if (!reference.empty()) {
    auto rpe = RelativePoseError(trajectory, reference, 1, PairingOptions());
    if (rpe.ok()) {
      j["rpe"] = {{"delta_frames", 1},
                  {"translation_m", nlohmann::json::parse(rpe->translation.ToJson())},
                  {"rotation_rad", nlohmann::json::parse(rpe->rotation.ToJson())}};
    }
  }
  return j;
}

// The log's TRUTH pose at each time: PairByTime's nearest sample within
// 10 ms, never interpolated; none unless every time has one.
std::optional<std::vector<Pose2>> TruthAt(const SensorLog& log, const std::vector<TimedPose>& at) {
  std::vector<double> truth_times, at_times;
  std::vector<Pose2> truth;
  for (const auto& r : log.records) {
    if (const auto* t = std::get_if<TruthRecord>(&r)) {
      truth_times.push_back(t->time_s);
      truth.push_back(t->pose);
    }
  }
  for (const TimedPose& p : at) at_times.push_back(p.time_s);
  PairingOptions nearest_only;
  nearest_only.max_gap_s = 0.0;
  auto pairs = PairByTime(truth_times, at_times, nearest_only);
  if (!pairs.ok() || pairs->size() != at.size()) return std::nullopt;
  std::vector<Pose2> out;
  for (const TimePair& p : *pairs) out.push_back(truth[p.before]);
  return out;
}

// How tightly consecutive keyframe scans overlap at the graph's poses and,
// where the log has TRUTH at every keyframe, at the reference's
// (eval/scan_consistency.h): the scans' own verdict on a reference.
Result<nlohmann::json> ScanConsistencyJson(const LaserSlam& slam, const SensorLog& log) {
  constexpr double kMargin = 0.02;
  std::vector<std::vector<Pose2>> trajectories = {slam.KeyframePoses()};
  const auto truth = TruthAt(log, slam.GraphTrajectory());
  if (truth) trajectories.push_back(*truth);
  const ScanConsistencyOptions options;
  auto c = ConsecutiveScanConsistency(slam.keyframe_points(), trajectories, options);
  if (!c.ok()) return c.status();
  if ((*c)[0].pair_fraction.empty()) return nlohmann::json();  // One keyframe: no pair.
  nlohmann::json j = {{"inlier_distance_m", options.inlier_distance},
                      {"pairs", (*c)[0].pair_fraction.size()},
                      {"graph", (*c)[0].mean},
                      {"reference", nullptr},
                      {"margin", kMargin},
                      {"graph_tighter", nullptr},
                      {"reference_tighter", nullptr}};
  if (truth) {
    j["reference"] = (*c)[1].mean;
    j["graph_tighter"] = PairsTighter((*c)[0], (*c)[1], kMargin);
    j["reference_tighter"] = PairsTighter((*c)[1], (*c)[0], kMargin);
  }
  return j;
}

Status CheckHasScans(const SensorLog& log, const std::string& path) {
  for (const auto& r : log.records) {
    if (std::holds_alternative<LaserScanRecord>(r)) return Status::Ok();
  }
  return Status::InvalidArgument(path +
                                 ": no LASER records; --front-end scan-matching needs raw scans "
                                 "(fullslam import carmen, fullslam simulate --scans)");
}

double LogSpan(const SensorLog& log) {
  double first = log.start_time_s.value_or(0.0), last = first;
  for (const auto& r : log.records) {
    std::visit([&](const auto& rec) { last = std::max(last, rec.time_s); }, r);
  }
  return last - first;
}

nlohmann::json Summary(const LaserRunArgs& args,
                       const LaserSlam& slam,
                       const SensorLog& log,
                       double run_s) {
  nlohmann::json j;
  j["log"] = args.log;
  j["front_end"] = "scan-matching";
  j["format_version"] = 1;
  j["config"] = {{"loop_closures", args.loop_closures},
                 {"local_map_keyframes", args.local_map_keyframes},
                 {"loop_search_every", args.loop_search_every},
                 {"loop_min_score", args.loop_min_score},
                 {"odometry_gate_probability", args.odometry_gate_probability},
                 {"override_gain", args.override_gain},
                 {"override_min_score", LaserSlam::Options().override_min_score},
                 {"loop_consistency_window", args.loop_consistency_window},
                 {"correlative_every_keyframe", !args.icp_first},
                 {"keep_refused_heading", !args.no_refused_heading},
                 {"calibrate_noise", args.calibration.enabled},
                 {"solve_every_keyframes", args.solve_every},
                 {"max_iterations", args.max_iterations}};
  j["graph"] = Accuracy(slam.GraphTrajectory(), log);
  j["graph"]["poses"] = slam.GraphTrajectory().size();
  j["graph"]["factors"] = slam.mapper().graph().factors().size();
  j["odometry"] = Accuracy(slam.DeadReckoning(), log);
  const auto& l = slam.loops();
  j["loop_closures"] = {{"searches", l.searches},
                        {"candidates", l.candidates},
                        {"verified", l.verified},
                        {"accepted", l.accepted},
                        {"rejected", l.rejected},
                        {"unconfirmed", l.unconfirmed},
                        {"outliers", l.outliers}};
  const double span = LogSpan(log);
  const auto scans = static_cast<double>(slam.scans_seen());
  j["scans"] = slam.scans_seen();
  j["keyframes"] = slam.GraphTrajectory().size();
  j["matches_failed"] = slam.matches_failed();
  j["matches_recovered"] = slam.matches_recovered();
  j["matches_refused"] = slam.matches_refused();
  j["matches_overriding_odometry"] = slam.matches_overriding_odometry();
  j["time"] = {{"match_s", slam.match_time_s()},
               {"loop_search_s", slam.loop_time_s()},
               {"solve_s", slam.solve_time_s()},
               {"per_scan_s", scans > 0 ? run_s / scans : 0.0},
               {"scan_period_s", scans > 0 ? span / scans : 0.0}};
  j["run_time_s"] = run_s;
  j["log_duration_s"] = span;
  j["realtime_factor"] = run_s > 0 ? span / run_s : 0.0;
  return j;
}

// Feeds every record of `log` to `slam` and finishes it; an interrupt or
// the first error (naming `path`) as the status.
Status RunOverLog(LaserSlam* slam, const SensorLog& log, const std::string& path) {
  const Status interrupted = Status::Cancelled("interrupted; no output written");
  for (const LogRecord& r : log.records) {
    if (Interrupted()) return interrupted;
    if (Status s = slam->Process(r); !s.ok()) {
      // A solve stopped by the interrupt fails with the solver's own words.
      return Interrupted() ? interrupted : Status(s.code(), path + ": " + s.message());
    }
  }
  if (Status s = slam->Finish(); !s.ok()) {
    return Interrupted() ? interrupted : Status(s.code(), path + ": " + s.message());
  }
  return Status::Ok();
}

// What --calibrate-noise reports of each run (there is no EKF here).
RunFigures LaserFigures(const LaserSlam& slam, const SensorLog& log, double run_s) {
  RunFigures f;
  const auto ate = AteAgainstLog(Positions(slam.GraphTrajectory()), log);
  if (ate) f.graph_ate_rmse = ate->rmse;
  f.graph = GraphChi2Dof(slam.mapper().graph());
  f.run_time_s = run_s;
  return f;
}

// The run, and with --calibrate-noise the second run on the calibrated log
// (*calibrated, which the returned LaserSlam reads); *run_s the time of the
// run returned (the first run's is in the calibration's "before").
Result<std::unique_ptr<LaserSlam>> RunLaser(const LaserRunArgs& args,
                                            const LaserSlam::Options& options,
                                            const SensorLog& log,
                                            const Console& console,
                                            RunCalibration* calibration,
                                            SensorLog* calibrated,
                                            double* run_s) {
  const auto first_start = std::chrono::steady_clock::now();
  auto slam = std::make_unique<LaserSlam>(log, options);
  if (Status s = RunOverLog(slam.get(), log, args.log); !s.ok()) return s;
  *run_s = Seconds(first_start);
  if (!args.calibration.enabled) return slam;
  console.Progress("calibrating the odometry's noise from the graph");
  auto scaled = calibration->Calibrate(
      slam->mapper().graph(), options.solver, {}, log, LaserFigures(*slam, log, *run_s));
  if (Interrupted()) return Status::Cancelled("interrupted; no output written");
  if (!scaled.ok()) return scaled.status();
  if (Status s = calibration->CheckEstimable(); !s.ok()) return s;
  *calibrated = std::move(scaled).value();
  console.Progress("running again with the calibrated noise");
  const auto second_start = std::chrono::steady_clock::now();
  slam = std::make_unique<LaserSlam>(*calibrated, options);
  if (Status s = RunOverLog(slam.get(), *calibrated, args.log); !s.ok()) return s;
  *run_s = Seconds(second_start);
  calibration->RecordAfter(LaserFigures(*slam, *calibrated, *run_s));
  return slam;
}

// "0.558", or for the reference "0.480 (graph tighter on 577 steps,
// reference on 144)"; "n/a" where there is none.
std::string ConsistencyOf(const nlohmann::json& c, const std::string& which) {
  if (c.is_null() || c[which].is_null()) return "n/a";
  char text[160];
  if (which == "graph") {
    std::snprintf(text, sizeof text, "%.3f", c["graph"].get<double>());
  } else {
    std::snprintf(text,
                  sizeof text,
                  "%.3f (graph tighter on %zu steps, reference on %zu)",
                  c["reference"].get<double>(),
                  c["graph_tighter"].get<std::size_t>(),
                  c["reference_tighter"].get<std::size_t>());
  }
  return text;
}
}  // namespace

int RunLaserSlam(const LaserRunArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  const Console console("run", args.quiet);
  EnableGracefulStop();
  LaserSlam::Options options;
  options.loop_closures = args.loop_closures;
  options.solve_every = args.solve_every;
  options.solver.max_iterations = args.max_iterations;
  options.local_map_keyframes = args.local_map_keyframes;
  options.loop_search_every = args.loop_search_every;
  options.loop_min_score = args.loop_min_score;
  options.odometry_gate_probability = args.odometry_gate_probability;
  options.override_gain = args.override_gain;
  options.loop_consistency_window = args.loop_consistency_window;
  options.correlative_every_keyframe = !args.icp_first;
  options.keep_refused_heading = !args.no_refused_heading;
  options.solver.callback = [](const Optimizer::IterationReport&) { return !Interrupted(); };
  if (Status s = options.Validate(); !s.ok()) return console.UsageError(s);
  ProtectInputFile(args.log);
  OutputFolder out;
  if (Status s = out.Create(args.output_dir); !s.ok()) return console.Error(s);
  std::vector<std::ostream*> files;
  for (const char* name : {"graph_trajectory.tum", "odometry.tum", "graph.g2o", "summary.json"}) {
    auto file = out.Open(name);
    if (!file.ok()) return console.Error(file.status());
    files.push_back(*file);
  }
  RunCalibration calibration(args.calibration);
  if (Status s = calibration.OpenOutput(args.log); !s.ok()) return console.ErrorOrUsage(s);
  auto log = ReadSensorLogFile(args.log);
  if (!log.ok()) return console.Error(log.status());
  if (Status s = CheckHasScans(*log, args.log); !s.ok()) return console.Error(s);
  if (Status s = WriteTruth(*log, &out); !s.ok()) return console.Error(s);
  SensorLog calibrated_log;
  double run_s = 0.0;
  auto ran = RunLaser(args, options, *log, console, &calibration, &calibrated_log, &run_s);
  if (!ran.ok()) return console.Error(ran.status());
  const LaserSlam& slam = **ran;
  *files[0] << "# timestamp tx ty tz qx qy qz qw (fullslam run: graph, scan matching)\n";
  WriteTum(slam.GraphTrajectory(), *files[0]);
  *files[1] << "# timestamp tx ty tz qx qy qz qw (fullslam run: odometry only)\n";
  WriteTum(slam.DeadReckoning(), *files[1]);
  if (Status s = WriteG2o(DocumentFromGraph(slam.mapper().graph()), *files[2]); !s.ok()) {
    return console.Error(s);
  }
  nlohmann::json j = Summary(args, slam, *log, run_s);
  // An evaluation that cannot be made loses no run: null and a warning.
  auto consistency = ScanConsistencyJson(slam, *log);
  if (!consistency.ok()) {
    console.Note("scan consistency not computed: " + consistency.status().message());
  }
  j["scan_consistency"] = consistency.ok() ? *consistency : nlohmann::json();
  if (args.calibration.enabled) j["calibration"] = calibration.ToJson();
  // The map at the graph's keyframe poses: built before anything is
  // written, so that an error leaves no output.
  const std::vector<Pose2> poses = slam.KeyframePoses();
  std::vector<PosedScan> posed;
  for (std::size_t k = 0; k < poses.size(); ++k) {
    posed.push_back({poses[k], &slam.keyframe_scans()[k]});
  }
  const auto map_start = std::chrono::steady_clock::now();
  auto grid = BuildOccupancyGrid(posed, OccupancyGridOptions());
  if (!grid.ok()) return console.Error(grid.status());
  j["map"] = {{"files", {"map.pgm", "map.yaml", "map.png"}},
              {"width", grid->width},
              {"height", grid->height},
              {"resolution_m", OccupancyGridOptions().resolution_m},
              {"time_s", Seconds(map_start)}};
  j["time_s"] = Seconds(start);
  WriteJson(j, *files[3]);
  if (Status s = WriteOccupancyMaps(*grid, poses, args.output_dir + "/map"); !s.ok()) {
    return console.Error(s);
  }
  if (Status s = out.Commit(); !s.ok()) return console.Error(s);
  if (Status s = calibration.Commit(); !s.ok()) return console.Error(s);
  const auto show = [](const nlohmann::json& v) {
    return v.is_null() ? std::string("n/a") : std::to_string(v.get<double>());
  };
  const nlohmann::json& g = j["graph"];
  console.Result(
      "run (scan matching): %zu scans, %zu keyframes in %.3f s (%.0fx real time); loop closures: "
      "%zu candidates, %zu accepted, %zu rejected, %zu unconfirmed, %zu outliers\n"
      "  ATE vs reference [m]: graph %s, odometry %s; RPE per keyframe: %s m, %s rad\n"
      "  consecutive scans within 3 cm: graph %s, reference %s -> %s",
      slam.scans_seen(),
      slam.GraphTrajectory().size(),
      run_s,
      j["realtime_factor"].get<double>(),
      slam.loops().candidates,
      slam.loops().accepted,
      slam.loops().rejected,
      slam.loops().unconfirmed,
      slam.loops().outliers,
      show(g["ate_rmse"]).c_str(),
      show(j["odometry"]["ate_rmse"]).c_str(),
      g["rpe"].is_null() ? "n/a" : show(g["rpe"]["translation_m"]["mean"]).c_str(),
      g["rpe"].is_null() ? "n/a" : show(g["rpe"]["rotation_rad"]["mean"]).c_str(),
      ConsistencyOf(j["scan_consistency"], "graph").c_str(),
      ConsistencyOf(j["scan_consistency"], "reference").c_str(),
      args.output_dir.c_str());
  if (args.calibration.enabled) calibration.Print(console);
  return kExitOk;
}

}  // namespace fullslam::tools
