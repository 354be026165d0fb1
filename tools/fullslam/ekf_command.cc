// fullslam ekf LOG -o OUTDIR: the EKF-SLAM baseline on a sensor log.
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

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
  std::string association = "jcbb";
  bool fej = true;
  bool sequential = false;
  double gate = 0.99;
  double new_gate = 0.9999;
  double unmapped_density = 0.1;
  int confirm = 3;
};

int Fail(const std::string& message) {
  std::fprintf(stderr, "fullslam ekf: error: %s\n", message.c_str());
  return 1;
}

int RunEkf(const EkfArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  auto method = AssociationMethodFromString(args.association);
  if (!method.ok()) return Fail(method.status().message());
  OutputFolder out;
  if (Status s = out.Create(args.output_dir); !s.ok()) return Fail(s.message());
  // Open the outputs first, so an unwritable folder fails before any work.
  auto trajectory_file = out.Open("trajectory.tum");
  auto map_file = out.Open("map.txt");
  auto series_file = out.Open("series.csv");
  auto summary_file = out.Open("summary.json");
  for (const auto* f : {&trajectory_file, &map_file, &series_file, &summary_file}) {
    if (!f->ok()) return Fail(f->status().message());
  }
  auto log = ReadSensorLogFile(args.log);
  if (!log.ok()) return Fail(log.status().message());
  if (Status s = CheckHasObservations(*log, args.log); !s.ok()) return Fail(s.message());
  if (Status s = WriteTruth(*log, &out); !s.ok()) return Fail(s.message());
  EkfFrontEnd::Options options;
  options.association = *method;
  options.ekf.fej = args.fej;
  options.batch_update = !args.sequential;
  options.gates.gate_probability = args.gate;
  options.gates.new_landmark_probability = args.new_gate;
  options.gates.unmapped_density = args.unmapped_density;
  options.confirm_sightings = args.confirm;
  EkfFrontEnd frontend(*log, options);
  const auto run_start = std::chrono::steady_clock::now();
  if (Status s = frontend.Run(*log); !s.ok()) return Fail(args.log + ": " + s.message());
  const double run_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - run_start).count();
  const RunMetrics metrics = EvaluateRun(frontend, *log);

  std::ostream& tum = *trajectory_file.value();
  tum << "# timestamp tx ty tz qx qy qz qw (fullslam ekf " << args.association << ")\n";
  std::vector<TimedPose> poses;
  for (const auto& e : frontend.trajectory()) poses.push_back(ToTimedPose(e.time_s, e.pose));
  WriteTum(poses, tum);
  WriteEkfMap(frontend, *map_file.value());
  WriteNeesSeries(metrics, *series_file.value());

  nlohmann::json j = EkfSummary(frontend, metrics);
  j["log"] = args.log;
  j["association"] = args.association;
  j["fej"] = args.fej;
  j["run_time_s"] = run_s;
  j["time_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  *summary_file.value() << j.dump(2) << '\n';
  if (Status s = out.Commit(); !s.ok()) return Fail(s.message());
  auto show = [](const std::optional<double>& v) {
    return v ? std::to_string(*v) : std::string("n/a");
  };
  std::printf(
      "ekf (%s%s): %zu scans in %.3f s; %d landmarks; ATE %s m; NEES pose %s, NIS %s; "
      "precision %s, recall %s -> %s\n",
      args.association.c_str(),
      args.fej ? ", FEJ" : "",
      frontend.scans().size(),
      run_s,
      frontend.num_confirmed(),
      metrics.ate ? std::to_string(metrics.ate->rmse).c_str() : "n/a",
      show(metrics.nees_pose_mean).c_str(),
      show(metrics.nis_mean).c_str(),
      show(metrics.precision).c_str(),
      show(metrics.recall).c_str(),
      args.output_dir.c_str());
  return 0;
}

}  // namespace

void AddEkfCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<EkfArgs>();
  CLI::App* cmd = app->add_subcommand("ekf", "Run the EKF-SLAM baseline on a sensor log");
  cmd->add_option("log", args->log, "Sensor log (fullslam format)")->required();
  cmd->add_option("-o,--output", args->output_dir, "Output folder")->required();
  cmd->add_option("--association", args->association, "known, nn or jcbb (default)");
  cmd->add_flag(
      "--fej,!--no-fej", args->fej, "First-Estimates Jacobians (default on; --no-fej: off)");
  cmd->add_flag("--sequential", args->sequential, "One correction per observation, not per scan");
  cmd->add_option("--gate", args->gate, "Association gate probability (chi-square)");
  cmd->add_option(
      "--new-gate",
      args->new_gate,
      "A new landmark only beyond this chi-square probability of every landmark (0.9999)");
  cmd->add_option("--unmapped-density",
                  args->unmapped_density,
                  "Landmarks per m^2 not in the map, for the association's support test "
                  "(0.1; 0 turns it off)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--confirm", args->confirm, "Sightings that confirm a tentative landmark");
  cmd->callback([run, args] { *run = [args] { return RunEkf(*args); }; });
}

}  // namespace fullslam::tools
