// fullslam plot OUTDIR: SVG plots and an HTML report of an `ekf`, `run` or
// `consistency` output folder (report/html_report.h).
#include <cstdio>
#include <memory>
#include <string>

#include <CLI/CLI.hpp>

#include "fullslam/commands.h"
#include "fullslam/report/html_report.h"

namespace fullslam::tools {
namespace {

int RunPlot(const std::string& dir) {
  auto outputs = PlotRunFolder(dir);
  if (!outputs.ok()) {
    std::fprintf(stderr, "fullslam plot: error: %s\n", outputs.status().message().c_str());
    return 1;
  }
  for (const auto& path : outputs->written) std::printf("wrote %s\n", path.c_str());
  for (const auto& note : outputs->notes) std::printf("%s\n", note.c_str());
  return 0;
}

}  // namespace

void AddPlotCommand(CLI::App* app, std::function<int()>* run) {
  auto dir = std::make_shared<std::string>();
  CLI::App* cmd = app->add_subcommand(
      "plot", "SVG plots and an HTML report of an ekf, run or consistency folder");
  cmd->add_option("dir", *dir, "Output folder of fullslam ekf, run or consistency")->required();
  cmd->callback([run, dir] { *run = [dir] { return RunPlot(*dir); }; });
}

}  // namespace fullslam::tools
