// fullslam import victoria-park|utias|freiburg DIR -o FILE.log
// fullslam import carmen FILE[.gz] -o FILE.log
#include <cstddef>
#include <cstdio>
#include <memory>
#include <string>
#include <utility>

#include <CLI/CLI.hpp>

#include "fullslam/cli.h"
#include "fullslam/commands.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/io/dataset_import.h"
#include "fullslam/io/sensor_log.h"

namespace fullslam::tools {
namespace {

struct ImportArgs {
  std::string dataset;
  std::string dir;
  std::string output;
  VictoriaParkOptions victoria;
  UtiasOptions utias;
  std::string motion_noise = "white";  // utias: MotionNoise by name.
  FreiburgOptions freiburg;
  CarmenOptions carmen;
  bool quiet = false;
};

int RunImport(const ImportArgs& args) {
  const Console console("import", args.quiet);
  AtomicFile out;
  if (Status s = OpenOutputs({{args.dir, "the dataset"}}, {{&out, args.output, "-o"}}); !s.ok()) {
    return console.ErrorOrUsage(s);
  }
  ImportReport report;
  Result<SensorLog> log = Status::InvalidArgument("unknown dataset '" + args.dataset + "'");
  if (args.dataset == "victoria-park") {
    log = ImportVictoriaPark(args.dir, args.victoria, &report);
  } else if (args.dataset == "utias") {
    UtiasOptions utias = args.utias;
    utias.motion_noise =
        args.motion_noise == "white" ? MotionNoise::kWhite : MotionNoise::kPerRecord;
    log = ImportUtias(args.dir, utias, &report);
  } else if (args.dataset == "freiburg") {
    log = ImportFreiburg(args.dir, args.freiburg, &report);
  } else if (args.dataset == "carmen") {
    log = ImportCarmen(args.dir, args.carmen, &report);
  }
  if (!log.ok()) return console.Error(log.status());
  if (Status s = WriteSensorLog(*log, out.stream()); !s.ok()) return console.Error(s);
  if (Status s = out.Commit(); !s.ok()) return console.Error(s);
  for (const auto& note : report.notes) console.Note(note);
  console.Result(
      "imported %s: %zu motion records, %zu scans, %zu observations, %zu true landmarks -> %s",
      args.dataset.c_str(),
      log->NumMotions(),
      log->NumScans() + log->NumLaserScans(),
      log->NumObservations(),
      log->landmarks.size(),
      args.output.c_str());
  return kExitOk;
}

}  // namespace

void AddImportCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<ImportArgs>();
  CLI::App* cmd = app->add_subcommand(
      "import", "Import a public dataset (range-bearing or CARMEN laser) as a sensor log");
  cmd->add_option("dataset", args->dataset, "The dataset's kind")
      ->check(OneOf({"victoria-park", "utias", "freiburg", "carmen"}))
      ->required();
  cmd->add_option("dir", args->dir, "The dataset's folder (carmen: the log file, gzipped or not)")
      ->required();
  cmd->add_option("-o,--output", args->output, "Output sensor log")->required();
  cmd->add_option("--robot", args->utias.robot, "utias: robot number")
      ->check(Integer(1, 5))
      ->capture_default_str();
  cmd->add_option("--motion-noise",
                  args->motion_noise,
                  "utias: white (sigma_v, sigma_omega are white-noise densities: a record over "
                  "dt gets sigma^2/dt) or per-record (each record sigma^2, whatever its dt)")
      ->check(OneOf({"white", "per-record"}))
      ->capture_default_str();
  cmd->add_option("--range-sigma", args->victoria.sigma_range, "victoria-park: range noise [m]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option(
         "--bearing-sigma", args->victoria.sigma_bearing, "victoria-park: bearing noise [rad]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option("--speed-sigma", args->victoria.sigma_speed, "victoria-park: speed noise [m/s]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option(
         "--steering-sigma", args->victoria.sigma_steering, "victoria-park: steering noise [rad]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option("--laser-sigma", args->carmen.sigma_range, "carmen: laser range noise [m]")
      ->check(Above(0))
      ->capture_default_str();
  cmd->add_option(
         "--max-range", args->carmen.max_range, "carmen: readings at or beyond are no returns [m]")
      ->check(Above(0))
      ->capture_default_str();
  // The odometry's random walk (CarmenOptions): a sigma after one metre
  // moved or one radian turned; variances add along the path.
  const std::pair<const char*, double*> odometry_noise[] = {
      {"--odom-xy-per-sqrt-m", &args->carmen.xy_per_sqrt_m},
      {"--odom-xy-per-sqrt-rad", &args->carmen.xy_per_sqrt_rad},
      {"--odom-theta-per-sqrt-m", &args->carmen.theta_per_sqrt_m},
      {"--odom-theta-per-sqrt-rad", &args->carmen.theta_per_sqrt_rad}};
  const char* what[] = {"translation noise (sigma, each axis) after one metre moved [m]",
                        "translation noise (sigma, each axis) after one radian turned [m]",
                        "heading noise (sigma) after one metre moved [rad]",
                        "heading noise (sigma) after one radian turned [rad]"};
  for (std::size_t i = 0; i < 4; ++i) {
    cmd->add_option(odometry_noise[i].first,
                    *odometry_noise[i].second,
                    std::string("carmen: odometry ") + what[i] + "; variances add along the path")
        ->check(AtLeast(0))
        ->capture_default_str();
  }
  AddQuietFlag(cmd, &args->quiet);
  cmd->callback([run, args] { *run = [args] { return RunImport(*args); }; });
}

}  // namespace fullslam::tools
