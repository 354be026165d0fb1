// fullslam ekf LOG -o OUTDIR: the EKF-SLAM baseline on a sensor log.
#include <sys/stat.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fullslam/commands.h"
#include "fullslam/eval/trajectory_file.h"
#include "fullslam/frontend/ekf_frontend.h"
#include "fullslam/frontend/run_metrics.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam::tools {
namespace {

struct EkfArgs {
  std::string log;
  std::string output_dir;
  std::string association = "jcbb";
  bool fej = false;
  bool sequential = false;
  double gate = 0.99;
  int confirm = 3;
};

int Fail(const std::string& message) {
  std::fprintf(stderr, "fullslam ekf: error: %s\n", message.c_str());
  return 1;
}

// Optional numbers become JSON null.
nlohmann::json Maybe(const std::optional<double>& v) {
  return v ? nlohmann::json(*v) : nlohmann::json();
}

int RunEkf(const EkfArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  auto method = AssociationMethodFromString(args.association);
  if (!method.ok()) return Fail(method.status().message());
  if (::mkdir(args.output_dir.c_str(), 0755) != 0 && errno != EEXIST) {
    return Fail("cannot create output folder '" + args.output_dir + "'");
  }
  AtomicFile trajectory_file, map_file, series_file, summary_file, truth_file, truth_map_file;
  for (auto [file, name] : {std::pair{&trajectory_file, "trajectory.tum"},
                            {&map_file, "map.txt"},
                            {&series_file, "series.csv"},
                            {&summary_file, "summary.json"}}) {
    if (Status s = file->Open(args.output_dir + "/" + name); !s.ok()) return Fail(s.message());
  }
  auto log = ReadSensorLogFile(args.log);
  if (!log.ok()) return Fail(log.status().message());
  // The truth beside the estimate, for `fullslam eval` and `fullslam plot`.
  std::vector<TimedPose> truth;
  for (const auto& r : log->records) {
    if (const auto* t = std::get_if<TruthRecord>(&r)) {
      TimedPose p;
      p.time_s = t->time_s;
      p.translation = Eigen::Vector3d(t->pose.x(), t->pose.y(), 0);
      p.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(t->pose.theta(), Eigen::Vector3d::UnitZ()));
      truth.push_back(p);
    } else if (const auto* g = std::get_if<PositionRecord>(&r)) {
      TimedPose p;  // A position without heading: the identity rotation.
      p.time_s = g->time_s;
      p.translation = Eigen::Vector3d(g->position.x(), g->position.y(), 0);
      truth.push_back(p);
    }
  }
  if (!truth.empty()) {
    if (Status s = truth_file.Open(args.output_dir + "/truth.tum"); !s.ok())
      return Fail(s.message());
    WriteTum(truth, truth_file.stream());
  }
  if (!log->landmarks.empty()) {
    if (Status s = truth_map_file.Open(args.output_dir + "/truth_landmarks.txt"); !s.ok()) {
      return Fail(s.message());
    }
    truth_map_file.stream() << "# id x y (truth)\n";
    for (const auto& [id, p] : log->landmarks) {
      truth_map_file.stream() << id << ' ' << FormatDouble(p.x()) << ' ' << FormatDouble(p.y())
                              << '\n';
    }
  }
  EkfFrontEnd::Options options;
  options.association = *method;
  options.ekf.fej = args.fej;
  options.batch_update = !args.sequential;
  options.gates.gate_probability = args.gate;
  options.confirm_sightings = args.confirm;
  EkfFrontEnd frontend(*log, options);
  const auto run_start = std::chrono::steady_clock::now();
  if (Status s = frontend.Run(*log); !s.ok()) return Fail(args.log + ": " + s.message());
  const double run_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - run_start).count();
  const RunMetrics metrics = EvaluateRun(frontend, *log);

  auto& tum = trajectory_file.stream();
  tum << "# timestamp tx ty tz qx qy qz qw (fullslam ekf " << args.association << ")\n";
  std::vector<TimedPose> poses;
  for (const auto& e : frontend.trajectory()) {
    TimedPose p;
    p.time_s = e.time_s;
    p.translation = Eigen::Vector3d(e.pose.x(), e.pose.y(), 0);
    p.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(e.pose.theta(), Eigen::Vector3d::UnitZ()));
    poses.push_back(p);
  }
  WriteTum(poses, tum);
  auto& map = map_file.stream();
  map << "# id x y cov_xx cov_xy cov_yy confirmed true_id\n";
  for (std::size_t k = 0; k < frontend.landmarks().size(); ++k) {
    const auto& l = frontend.landmarks()[k];
    const Eigen::Vector2d p = frontend.ekf().landmark(static_cast<int>(k));
    const Eigen::Matrix2d c = frontend.ekf().landmark_covariance(static_cast<int>(k));
    map << l.id << ' ' << FormatDouble(p.x()) << ' ' << FormatDouble(p.y()) << ' '
        << FormatDouble(c(0, 0)) << ' ' << FormatDouble(c(0, 1)) << ' ' << FormatDouble(c(1, 1))
        << ' ' << (l.confirmed ? 1 : 0) << ' ' << l.true_id << '\n';
  }
  auto& series = series_file.stream();
  series << "time_s,nees_pose\n";
  for (const auto& [t, nees] : metrics.nees_pose)
    series << FormatDouble(t) << ',' << FormatDouble(nees) << '\n';

  nlohmann::json j;
  j["log"] = args.log;
  j["association"] = args.association;
  j["fej"] = args.fej;
  j["ate_rmse"] = metrics.ate ? nlohmann::json(metrics.ate->rmse) : nlohmann::json();
  j["ate_reference"] = metrics.ate_reference;
  if (metrics.ate) {
    j["ate"] = {{"rmse", metrics.ate->rmse},
                {"mean", metrics.ate->mean},
                {"median", metrics.ate->median},
                {"max", metrics.ate->max},
                {"count", metrics.ate->count}};
  }
  j["landmarks"] = frontend.num_confirmed();
  j["landmarks_tentative"] =
      static_cast<int>(frontend.landmarks().size()) - frontend.num_confirmed();
  j["nees_pose_mean"] = Maybe(metrics.nees_pose_mean);
  j["nees_landmark_mean"] = Maybe(metrics.nees_landmark_mean);
  j["nis_mean"] = Maybe(metrics.nis_mean);
  j["precision"] = Maybe(metrics.precision);
  j["recall"] = Maybe(metrics.recall);
  j["associations"] = metrics.associations;
  j["ambiguous_dropped"] = metrics.ambiguous;
  j["scans"] = frontend.scans().size();
  j["jcbb_budget_exhausted_scans"] = frontend.jcbb_budget_exhaustions();
  j["run_time_s"] = run_s;
  j["time_s"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  summary_file.stream() << j.dump(2) << '\n';
  for (AtomicFile* f : {&trajectory_file, &map_file, &series_file, &summary_file}) {
    if (Status s = f->Commit(); !s.ok()) return Fail(s.message());
  }
  if (!truth.empty()) {
    if (Status s = truth_file.Commit(); !s.ok()) return Fail(s.message());
  }
  if (!log->landmarks.empty()) {
    if (Status s = truth_map_file.Commit(); !s.ok()) return Fail(s.message());
  }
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
  cmd->add_flag("--fej", args->fej, "First-Estimates Jacobians");
  cmd->add_flag("--sequential", args->sequential, "One correction per observation, not per scan");
  cmd->add_option("--gate", args->gate, "Association gate probability (chi-square)");
  cmd->add_option("--confirm", args->confirm, "Sightings that confirm a tentative landmark");
  cmd->callback([run, args] { *run = [args] { return RunEkf(*args); }; });
}

}  // namespace fullslam::tools
