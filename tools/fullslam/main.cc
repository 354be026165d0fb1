// fullslam: one program, one subcommand per job (README.md).
#include <cstdio>
#include <functional>

#include <CLI/CLI.hpp>

#include "fullslam/commands.h"

int main(int argc, char** argv) {
  CLI::App app{"fullslam: graph-based full SLAM (Ceres + SuiteSparse) and its EKF baseline"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "fullslam 0.1.0");
  std::function<int()> run;
  fullslam::tools::AddOptimizeCommand(&app, &run);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  return run ? run() : 2;
}
