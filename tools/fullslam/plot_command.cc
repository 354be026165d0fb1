// fullslam plot OUTDIR: SVG plots and an HTML report of an `ekf`, `run` or
// `consistency` output folder (report/html_report.h).
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "fullslam/cli.h"
#include "fullslam/commands.h"
#include "fullslam/report/html_report.h"

namespace fullslam::tools {
namespace {

struct PlotArgs {
  std::string dir;
  bool quiet = false;
};

int RunPlot(const PlotArgs& args) {
  const Console console("plot", args.quiet);
  auto outputs = PlotRunFolder(args.dir);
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
  AddQuietFlag(cmd, &args->quiet);
  cmd->callback([run, args] { *run = [args] { return RunPlot(*args); }; });
}

}  // namespace fullslam::tools
