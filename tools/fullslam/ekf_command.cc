// fullslam ekf LOG -o OUTDIR: the online filter command — the EKF-SLAM
// baseline, or any online estimator (--estimator ekf|ukf|eif|seif|fastslam2),
// behind the same front end on a sensor log.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fullslam/cli.h"
#include "fullslam/commands.h"
#include "fullslam/eval/run_metrics.h"
#include "fullslam/eval/trajectory_file.h"
#include "fullslam/frontend/ekf_frontend.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/io/sensor_log.h"
#include "fullslam/run_outputs.h"

namespace fullslam::tools {
namespace {

struct EkfArgs {
  std::string log;
  std::string output_dir;
  bool sequential = false;
  bool quiet = false;
  FrontEndArgs frontend;
};

int RunEkf(const EkfArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  const Console console("ekf", args.quiet);
  EkfFrontEnd::Options options;
  if (Status s = ApplyFrontEndArgs(args.frontend, &options); !s.ok()) {
    return console.UsageError(s);
  }
  options.batch_update = !args.sequential;
  ProtectInputFile(args.log);  // No output may replace it (io/atomic_file.h).
  OutputFolder out;
  if (Status s = out.Create(args.output_dir); !s.ok()) return console.Error(s);
  // Open the outputs first, so an unwritable folder fails before any work.
  auto trajectory_file = out.Open("trajectory.tum");
  auto map_file = out.Open("map.txt");
  auto series_file = out.Open("series.csv");
  auto summary_file = out.Open("summary.json");
  for (const auto* f : {&trajectory_file, &map_file, &series_file, &summary_file}) {
    if (!f->ok()) return console.Error(f->status());
  }
  auto log = ReadSensorLogFile(args.log);
  if (!log.ok()) return console.Error(log.status());
  if (Status s = CheckHasObservations(*log, args.log); !s.ok()) return console.Error(s);
  if (Status s = WriteTruth(*log, &out); !s.ok()) return console.Error(s);
  EkfFrontEnd frontend(*log, options);
  const auto run_start = std::chrono::steady_clock::now();
  if (Status s = frontend.Run(*log); !s.ok())
    return console.Error(Status(s.code(), args.log + ": " + s.message()));
  const double run_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - run_start).count();
  for (const std::string& note : frontend.notes()) console.Note(note);  // Per-scan limits hit.
  const RunMetrics metrics = EvaluateRun(frontend, *log);

  std::ostream& tum = *trajectory_file.value();
  tum << "# timestamp tx ty tz qx qy qz qw (fullslam ekf " << args.frontend.association << ")\n";
  std::vector<TimedPose> poses;
  for (const auto& e : frontend.trajectory()) poses.push_back(ToTimedPose(e.time_s, e.pose));
  WriteTum(poses, tum);
  WriteEkfMap(frontend, *map_file.value());
  WriteNeesSeries(metrics, *series_file.value());

  nlohmann::json j = EkfSummary(frontend, metrics);
  j["log"] = args.log;
  j["association"] = args.frontend.association;
  j["estimator"] = args.frontend.estimator;
  j["fej"] = args.frontend.fej;
  j["mutual_exclusion"] = args.frontend.mutual_exclusion;
  j["run_time_s"] = run_s;
  j["time_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  WriteJson(j, *summary_file.value());
  if (Status s = out.Commit(); !s.ok()) return console.Error(s);
  auto show = [](const std::optional<double>& v) {
    return v ? std::to_string(*v) : std::string("n/a");
  };
  console.Result(
      "%s (%s%s): %zu scans in %.3f s; %d landmarks; ATE %s m; NEES pose %s, NIS %s; "
      "precision %s, recall %s -> %s",
      args.frontend.estimator.c_str(),
      args.frontend.association.c_str(),
      args.frontend.fej && args.frontend.estimator == "ekf" ? ", FEJ" : "",
      frontend.scans().size(),
      run_s,
      frontend.num_confirmed(),
      metrics.ate ? std::to_string(metrics.ate->rmse).c_str() : "n/a",
      show(metrics.nees_pose_mean).c_str(),
      show(metrics.nis_mean).c_str(),
      show(j["precision"].is_null() ? std::nullopt : std::optional<double>(j["precision"])).c_str(),
      show(j["recall"].is_null() ? std::nullopt : std::optional<double>(j["recall"])).c_str(),
      args.output_dir.c_str());
  return kExitOk;
}

}  // namespace

void AddEkfCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<EkfArgs>();
  CLI::App* cmd = app->add_subcommand(
      "ekf", "Run an online filter (the EKF-SLAM baseline by default) on a sensor log");
  cmd->add_option("log", args->log, "Sensor log (fullslam format)")->required();
  cmd->add_option("-o,--output", args->output_dir, "Output folder")->required();
  AddFrontEndFlags(cmd, &args->frontend);
  cmd->add_flag("--sequential", args->sequential, "One correction per observation, not per scan");
  AddQuietFlag(cmd, &args->quiet);
  cmd->callback([run, args] { *run = [args] { return RunEkf(*args); }; });
}

}  // namespace fullslam::tools
