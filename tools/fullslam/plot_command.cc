// fullslam plot OUTDIR [--laser-log LOG]: SVG plots and an HTML report of an
// `ekf`, `run` or `consistency` output folder (report/html_report.h), and
// with a log of raw LASER scans the occupancy-grid maps of the run
// (report/occupancy_grid.h).
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "fullslam/cli.h"
#include "fullslam/commands.h"
#include "fullslam/io/atomic_file.h"
#include "fullslam/report/html_report.h"

namespace fullslam::tools {
namespace {

struct PlotArgs {
  std::string dir;
  bool quiet = false;
  PlotOptions options;
};

int RunPlot(const PlotArgs& args) {
  const Console console("plot", args.quiet);
  if (!args.options.laser_log.empty()) ProtectInputFile(args.options.laser_log);
  auto outputs = PlotRunFolder(args.dir, args.options);
  if (!outputs.ok()) return console.Error(outputs.status());
  for (const auto& path : outputs->written) console.Result("wrote %s", path.c_str());
  for (const auto& note : outputs->notes) console.Note(note);
  return kExitOk;
}

}  // namespace

void AddPlotCommand(CLI::App* app, std::function<int()>* run) {
  auto args = std::make_shared<PlotArgs>();
  CLI::App* cmd = app->add_subcommand(
      "plot", "SVG plots and an HTML report of an ekf, run or consistency folder");
  cmd->add_option("dir", args->dir, "Output folder of fullslam ekf, run or consistency")
      ->required();
  OccupancyGridOptions& grid = args->options.grid;
  CLI::Option* laser_log = cmd->add_option(
      "--laser-log",
      args->options.laser_log,
      "Sensor log with the run's raw LASER scans: write map.pgm, map.yaml and "
      "map.png (occupancy grid at the estimate's poses; map_truth.* at truth.tum's)");
  cmd->add_option("--map-resolution", grid.resolution_m, "Occupancy grid cell side [m]")
      ->check(Above(0))
      ->needs(laser_log)
      ->capture_default_str();
  cmd->add_option("--map-max-range",
                  grid.max_range_m,
                  "Returns farther than this clear the grid up to it and mark nothing [m]")
      ->check(Above(0))
      ->needs(laser_log)
      ->capture_default_str();
  cmd->add_option("--map-free-range",
                  grid.max_free_range_m,
                  "How far a beam with no return clears the grid [m] (0: not at all)")
      ->check(AtLeast(0))
      ->needs(laser_log)
      ->capture_default_str();
  AddQuietFlag(cmd, &args->quiet);
  cmd->callback([run, args] { *run = [args] { return RunPlot(*args); }; });
}

}  // namespace fullslam::tools
