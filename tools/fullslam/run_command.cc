// fullslam run LOG -o OUTDIR: online full SLAM — the EKF front end feeding a
// pose–landmark graph that Ceres solves every K steps (slam/online_slam.h).
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <set>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "fullslam/commands.h"
#include "fullslam/eval/trajectory_file.h"
#include "fullslam/interrupt.h"
#include "fullslam/io/graph_io.h"
#include "fullslam/run_outputs.h"
#include "fullslam/slam/online_slam.h"

namespace fullslam::tools {
namespace {

struct RunArgs {
  std::string log;
  std::string output_dir;
  std::string association = "jcbb";
  int solve_every = 100;
  bool fej = true;
  double gate = 0.99;
  double new_gate = 0.9999;
  double unmapped_density = 0.1;
  std::string robust;  // KERNEL[:SCALE] on the range–bearing factors.
  int confirm = 3;
  std::string solver = "gn";
  std::string linear_solver = "auto";
  int max_iterations = 100;
  bool rebuild = false;
  bool no_covariances = false;
  bool quiet = false;
};

int Fail(const std::string& message) {
  std::fprintf(stderr, "fullslam run: error: %s\n", message.c_str());
  return 1;
}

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

nlohmann::json AteJson(const std::optional<ErrorStats>& ate) {
  if (!ate) return nullptr;
  return {{"rmse", ate->rmse},
          {"mean", ate->mean},
          {"median", ate->median},
          {"max", ate->max},
          {"count", ate->count}};
}

std::vector<TimedPosition> Positions(const std::vector<TimedPose>& poses) {
  std::vector<TimedPosition> out;
  out.reserve(poses.size());
  for (const auto& p : poses) out.push_back({p.time_s, p.translation});
  return out;
}

int RunOnline(const RunArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  InstallInterruptHandler();
  OnlineSlam::Options options;
  auto method = AssociationMethodFromString(args.association);
  if (!method.ok()) return Fail(method.status().message());
  options.frontend.association = *method;
  options.frontend.ekf.fej = args.fej;
  options.frontend.gates.gate_probability = args.gate;
  options.frontend.gates.new_landmark_probability = args.new_gate;
  options.frontend.gates.unmapped_density = args.unmapped_density;
  if (!args.robust.empty()) {
    auto robust = RobustLossFromString(args.robust);
    if (!robust.ok()) return Fail("--robust: " + robust.status().message());
    options.landmark_robust = *robust;
  }
  options.frontend.confirm_sightings = args.confirm;
  auto minimizer = MinimizerTypeFromString(args.solver);
  if (!minimizer.ok()) return Fail(minimizer.status().message());
  auto linear = LinearSolverChoiceFromString(args.linear_solver);
  if (!linear.ok()) return Fail(linear.status().message());
  options.solver.minimizer = *minimizer;
  options.solver.linear_solver = *linear;
  options.solver.max_iterations = args.max_iterations;
  options.solver.callback = [](const Optimizer::IterationReport&) { return !Interrupted(); };
  options.solve_every = args.solve_every;
  options.keep_problem = !args.rebuild;
  if (Status s = options.Validate(); !s.ok()) return Fail(s.message());

  OutputFolder out;
  if (Status s = out.Create(args.output_dir); !s.ok()) return Fail(s.message());
  std::vector<Result<std::ostream*>> files;
  for (const char* name : {"ekf_trajectory.tum",
                           "graph_trajectory.tum",
                           "odometry.tum",
                           "ekf_map.txt",
                           "graph_map.txt",
                           "graph.g2o",
                           "solves.csv",
                           "series.csv",
                           "summary.json"}) {
    files.push_back(out.Open(name));
    if (!files.back().ok()) return Fail(files.back().status().message());
  }
  auto stream = [&](int i) -> std::ostream& { return *files[static_cast<std::size_t>(i)].value(); };

  auto log = ReadSensorLogFile(args.log);
  if (!log.ok()) return Fail(log.status().message());
  if (Status s = CheckHasObservations(*log, args.log); !s.ok()) return Fail(s.message());
  if (Status s = WriteTruth(*log, &out); !s.ok()) return Fail(s.message());

  OnlineSlam slam(*log, options);
  Progress progress(args.quiet);
  const auto run_start = std::chrono::steady_clock::now();
  int steps = 0;
  for (std::size_t i = 0; i < log->records.size(); ++i) {
    const LogRecord& r = log->records[i];
    if (Status s = slam.Process(r); !s.ok()) {
      if (Interrupted()) return Fail("interrupted; no output written");
      return Fail(args.log + ": " + s.message());
    }
    if (std::holds_alternative<OdometryRecord>(r) || std::holds_alternative<VelocityRecord>(r)) {
      ++steps;
    }
    if (Interrupted()) return Fail("interrupted; no output written");
    progress.Update(i + 1, log->records.size(), steps);
  }
  if (Status s = slam.Finish(); !s.ok()) {
    if (Interrupted()) return Fail("interrupted; no output written");
    return Fail(s.message());
  }
  const double run_s = Seconds(run_start);

  // Graph landmark covariances (one Ceres Covariance over all of them).
  const std::map<int, Eigen::Vector2d> graph_landmarks = slam.GraphLandmarks();
  std::vector<Key> landmark_keys;
  landmark_keys.reserve(graph_landmarks.size());
  for (const auto& [id, p] : graph_landmarks) {
    landmark_keys.push_back(slam.landmark_id_offset() + id);
  }
  std::vector<Eigen::MatrixXd> landmark_covariances;
  double covariance_s = 0.0;
  if (!args.no_covariances && !landmark_keys.empty()) {
    const auto covariance_start = std::chrono::steady_clock::now();
    auto c = slam.mutable_mapper().Marginals(landmark_keys);
    covariance_s = Seconds(covariance_start);
    if (c.ok()) {
      landmark_covariances = std::move(c).value();
    } else {
      std::fprintf(stderr, "fullslam run: note: %s\n", c.status().message().c_str());
    }
  }

  // Trajectories.
  std::vector<TimedPose> ekf_poses;
  ekf_poses.reserve(slam.frontend().trajectory().size());
  for (const auto& e : slam.frontend().trajectory()) {
    ekf_poses.push_back(ToTimedPose(e.time_s, e.pose));
  }
  const std::vector<TimedPose> graph_poses = slam.GraphTrajectory();
  const std::vector<TimedPose> odometry_poses = slam.DeadReckoning();
  stream(0) << "# timestamp tx ty tz qx qy qz qw (fullslam run: EKF " << args.association << ")\n";
  WriteTum(ekf_poses, stream(0));
  stream(1) << "# timestamp tx ty tz qx qy qz qw (fullslam run: graph)\n";
  WriteTum(graph_poses, stream(1));
  stream(2) << "# timestamp tx ty tz qx qy qz qw (fullslam run: odometry only)\n";
  WriteTum(odometry_poses, stream(2));
  WriteEkfMap(slam.frontend(), stream(3));
  stream(4) << "# id x y cov_xx cov_xy cov_yy (graph; covariances empty with --no-covariances)\n";
  std::size_t k = 0;
  for (const auto& [id, p] : graph_landmarks) {
    stream(4) << id << ' ' << FormatDouble(p.x()) << ' ' << FormatDouble(p.y());
    if (k < landmark_covariances.size()) {
      const Eigen::MatrixXd& c = landmark_covariances[k];
      stream(4) << ' ' << FormatDouble(c(0, 0)) << ' ' << FormatDouble(c(0, 1)) << ' '
                << FormatDouble(c(1, 1));
    }
    stream(4) << '\n';
    ++k;
  }
  if (Status s = WriteG2o(DocumentFromGraph(slam.mapper().graph()), stream(5)); !s.ok()) {
    return Fail(s.message());
  }
  stream(6) << "step,log_time_s,poses,landmarks,factors,iterations,solve_time_s,total_time_s,"
               "initial_chi2,final_chi2\n";
  for (const auto& s : slam.solves()) {
    stream(6) << s.step << ',' << FormatDouble(s.log_time_s) << ',' << s.poses << ',' << s.landmarks
              << ',' << s.factors << ',' << s.summary.iterations << ','
              << FormatDouble(s.summary.solve_time_s) << ',' << FormatDouble(s.summary.time_s)
              << ',' << FormatDouble(s.summary.initial_chi2) << ','
              << FormatDouble(s.summary.final_chi2) << '\n';
  }
  const RunMetrics metrics = EvaluateRun(slam.frontend(), *log);
  WriteNeesSeries(metrics, stream(7));

  std::string reference;
  Alignment graph_alignment, ekf_alignment;
  const auto graph_ate = AteAgainstLog(Positions(graph_poses), *log, &reference, &graph_alignment);
  // The three trajectories are scored at the graph's pose times (one per
  // scan), so that each is paired with the same reference samples: the EKF
  // and dead reckoning also have a pose per motion record (Victoria Park: 10
  // per scan), which would pair them with GPS fixes the graph never sees.
  std::set<double> graph_times;
  for (const auto& p : graph_poses) graph_times.insert(p.time_s);
  const auto at_graph_times = [&graph_times](const std::vector<TimedPose>& poses) {
    std::vector<TimedPose> out;
    for (const auto& p : poses) {
      if (graph_times.count(p.time_s) != 0) out.push_back(p);
    }
    return out;
  };
  const auto ekf_ate =
      AteAgainstLog(Positions(at_graph_times(ekf_poses)), *log, nullptr, &ekf_alignment);
  const bool trajectory_aligned = ekf_ate.has_value() && graph_ate.has_value();
  // Map error by true identity (each landmark's creating observation).
  std::map<int, Eigen::Vector2d> ekf_by_truth, graph_by_truth;
  std::map<int, int> true_id_of;
  const auto& ekf_landmarks = slam.frontend().landmarks();
  for (std::size_t i = 0; i < ekf_landmarks.size(); ++i) {
    const auto& l = ekf_landmarks[i];
    true_id_of[l.id] = l.true_id;
    if (l.confirmed && l.true_id >= 0) {
      ekf_by_truth.emplace(l.true_id, slam.frontend().ekf().landmark(static_cast<int>(i)));
    }
  }
  for (const auto& [id, p] : graph_landmarks) {
    auto t = true_id_of.find(id);
    if (t != true_id_of.end() && t->second >= 0) graph_by_truth.emplace(t->second, p);
  }
  const auto ekf_map_error =
      MapErrorAgainstLog(ekf_by_truth, *log, trajectory_aligned ? &ekf_alignment : nullptr);
  const auto graph_map_error =
      MapErrorAgainstLog(graph_by_truth, *log, trajectory_aligned ? &graph_alignment : nullptr);
  const auto odometry_ate = AteAgainstLog(Positions(at_graph_times(odometry_poses)), *log);
  double solve_total = 0.0;
  for (const auto& s : slam.solves()) solve_total += s.summary.time_s;
  const auto& last = slam.solves().back();
  double log_start = log->start_time_s.value_or(0.0), log_end = log_start;
  for (const auto& r : log->records) {
    std::visit([&](const auto& rec) { log_end = std::max(log_end, rec.time_s); }, r);
  }
  const double log_duration = log_end - log_start;

  nlohmann::json j;
  j["log"] = args.log;
  j["association"] = args.association;
  j["config"] = {{"solve_every", args.solve_every},
                 {"association", args.association},
                 {"fej", args.fej},
                 {"gate", args.gate},
                 {"new_gate", args.new_gate},
                 {"unmapped_density", args.unmapped_density},
                 {"robust", args.robust.empty() ? "none" : args.robust},
                 {"confirm", args.confirm},
                 {"solver", args.solver},
                 {"linear_solver", args.linear_solver},
                 {"max_iterations", args.max_iterations},
                 {"keep_problem", !args.rebuild}};
  j["ekf"] = EkfSummary(slam.frontend(), metrics);
  // At the graph's pose times (above); `ate_all_poses`: over every EKF pose.
  j["ekf"]["ate_all_poses"] = j["ekf"]["ate"];
  j["ekf"]["ate_rmse"] = ekf_ate ? nlohmann::json(ekf_ate->rmse) : nlohmann::json();
  j["ekf"]["ate"] = AteJson(ekf_ate);
  j["ekf"]["map_error"] = AteJson(ekf_map_error);
  j["graph"] = {{"ate_rmse", graph_ate ? nlohmann::json(graph_ate->rmse) : nlohmann::json()},
                {"ate", AteJson(graph_ate)},
                {"landmarks", graph_landmarks.size()},
                {"poses", graph_poses.size()},
                {"factors", slam.mapper().graph().factors().size()},
                {"final_chi2", last.summary.final_chi2},
                {"map_error", AteJson(graph_map_error)},
                {"landmark_covariance_time_s", covariance_s}};
  j["odometry"] = {
      {"ate_rmse", odometry_ate ? nlohmann::json(odometry_ate->rmse) : nlohmann::json()},
      {"ate", AteJson(odometry_ate)}};
  j["ate_reference"] = reference;
  j["map_alignment"] = trajectory_aligned ? "trajectory" : "landmarks";
  j["solves"] = slam.solves().size();
  j["solve_time_s"] = {
      {"total", solve_total}, {"last", last.summary.time_s}, {"last_poses", last.poses}};
  j["steps"] = steps;
  j["run_time_s"] = run_s;
  j["log_duration_s"] = log_duration;
  j["realtime_factor"] = run_s > 0 ? log_duration / run_s : 0.0;
  j["time_s"] = Seconds(start);
  stream(8) << j.dump(2) << '\n';
  if (Status s = out.Commit(); !s.ok()) return Fail(s.message());

  auto show = [](const std::optional<ErrorStats>& a) {
    return a ? std::to_string(a->rmse) : std::string("n/a");
  };
  std::printf(
      "run (%s, solve every %d): %d steps, %zu scans in %.3f s (%.0fx real time); "
      "%zu solves, %.3f s solving (last %.3f s at %zu poses)\n"
      "  ATE vs %s [m]: graph %s, EKF %s, odometry %s; landmarks: graph %zu, EKF %d; map error "
      "[m]: graph %s, EKF %s -> %s\n",
      args.association.c_str(),
      args.solve_every,
      steps,
      slam.frontend().scans().size(),
      run_s,
      run_s > 0 ? log_duration / run_s : 0.0,
      slam.solves().size(),
      solve_total,
      last.summary.time_s,
      last.poses,
      reference.empty() ? "nothing" : reference.c_str(),
      show(graph_ate).c_str(),
      show(ekf_ate).c_str(),
      show(odometry_ate).c_str(),
      graph_landmarks.size(),
      slam.frontend().num_confirmed(),
      show(graph_map_error).c_str(),
      show(ekf_map_error).c_str(),
      args.output_dir.c_str());
  return 0;
}

}  // namespace

void AddRunCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<RunArgs>();
  CLI::App* cmd = app->add_subcommand(
      "run", "Online full SLAM: EKF front end, pose-landmark graph solved every K steps");
  cmd->add_option("log", args->log, "Sensor log (fullslam format)")->required();
  cmd->add_option("-o,--output", args->output_dir, "Output folder")->required();
  cmd->add_option("--solve-every",
                  args->solve_every,
                  "Solve the graph every K motion steps (0: at the end only)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--association", args->association, "known, nn or jcbb (default)");
  cmd->add_flag("--fej,!--no-fej",
                args->fej,
                "First-Estimates Jacobians in the EKF (default on; --no-fej: off)");
  cmd->add_option("--gate", args->gate, "Association gate probability (chi-square)");
  cmd->add_option(
      "--new-gate",
      args->new_gate,
      "A new landmark only beyond this chi-square probability of every landmark (0.9999)");
  cmd->add_option("--robust",
                  args->robust,
                  "Kernel on the graph's range-bearing factors, KERNEL[:SCALE]: huber, cauchy, "
                  "soft_l1, arctan, tukey (default none)");
  cmd->add_option("--unmapped-density",
                  args->unmapped_density,
                  "Landmarks per m^2 not in the map, for the association's support test "
                  "(0.1; 0 turns it off)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--confirm", args->confirm, "Sightings that confirm a tentative landmark");
  cmd->add_option("--solver", args->solver, "gn (default), lm or dogleg");
  cmd->add_option("--linear-solver", args->linear_solver, "auto (default), cholmod or schur");
  cmd->add_option("--max-iterations", args->max_iterations, "Per solve (default 100)");
  cmd->add_flag(
      "--rebuild", args->rebuild, "Build the Ceres problem anew for every solve (to compare)");
  cmd->add_flag("--no-covariances", args->no_covariances, "Skip the graph's landmark covariances");
  cmd->add_flag("-q,--quiet", args->quiet, "No progress output");
  cmd->callback([run, args] { *run = [args] { return RunOnline(*args); }; });
}

}  // namespace fullslam::tools
