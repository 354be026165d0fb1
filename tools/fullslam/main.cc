// fullslam: one program, one subcommand per job (README.md).
#include <malloc.h>

#include <cstdio>
#include <exception>
#include <functional>

#include <CLI/CLI.hpp>

#include "fullslam/cli.h"
#include "fullslam/commands.h"
#include "fullslam/interrupt.h"

namespace {

int Main(int argc, char** argv) {
  CLI::App app{"fullslam: graph-based full SLAM (Ceres + SuiteSparse) and its EKF baseline"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "fullslam 0.1.0");
  std::function<int()> run;
  fullslam::tools::AddCommandsFor(&app, &run, argc, argv);
  // Every command: a signal removes the outputs' temporary files
  // (interrupt.h); commands that poll for it stop gracefully instead.
  fullslam::tools::InstallInterruptHandler();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // --help and --version exit 0, every other parse error is a usage error.
    if (e.get_exit_code() == static_cast<int>(CLI::ExitCodes::Success)) return app.exit(e);
    std::fprintf(stderr,
                 "fullslam: error: %s\nRun with --help for more information.\n",
                 fullslam::tools::ShortenLongWords(e.what()).c_str());
    return fullslam::tools::kExitUsage;
  }
  return run ? run() : fullslam::tools::kExitUsage;
}

}  // namespace

int main(int argc, char** argv) {
  // A batch program that builds large arrays once: serve them from the heap
  // and keep freed memory, instead of fresh mmap'd pages that each fault in
  // (measured on M3500: 5478 → 3931 page faults, 114 → 90 ms).
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
  mallopt(M_TOP_PAD, 64 << 20);
  try {
    return Main(argc, argv);
  } catch (const std::exception& e) {
    // Out of memory and the like: say so, exit non-zero, write nothing.
    std::fprintf(stderr, "fullslam: error: %s\n", e.what());
  } catch (...) {
    std::fprintf(stderr, "fullslam: error: unknown exception\n");
  }
  return fullslam::tools::kExitFailure;
}
