// The subcommands of the fullslam program: each registers its flags on the
// CLI11 app and returns the process exit code when run.
#ifndef FULLSLAM_TOOLS_COMMANDS_H_
#define FULLSLAM_TOOLS_COMMANDS_H_

#include <functional>

#include <CLI/CLI.hpp>

namespace fullslam::tools {

// Adds `optimize` to `app`; `run` is set to the function that executes it.
void AddOptimizeCommand(CLI::App* app, std::function<int()>* run);
void AddSimulateCommand(CLI::App* app, std::function<int()>* run);
void AddImportCommand(CLI::App* app, std::function<int()>* run);
void AddEkfCommand(CLI::App* app, std::function<int()>* run);
void AddEvalCommand(CLI::App* app, std::function<int()>* run);
void AddPlotCommand(CLI::App* app, std::function<int()>* run);
void AddRunCommand(CLI::App* app, std::function<int()>* run);
void AddConsistencyCommand(CLI::App* app, std::function<int()>* run);
void AddCorruptCommand(CLI::App* app, std::function<int()>* run);
void AddExtractCommand(CLI::App* app, std::function<int()>* run);
void AddCampaignCommand(CLI::App* app, std::function<int()>* run);
// All eleven, in the order --help lists them.
void AddAllCommands(CLI::App* app, std::function<int()>* run);
// The command argv[1] names alone, or all of them when it names none (a
// global flag, a typo): building every command's options costs each run
// ~1.5 ms and 60 fresh heap pages, a thirtieth of a small graph's optimize.
void AddCommandsFor(CLI::App* app, std::function<int()>* run, int argc, char** argv);

}  // namespace fullslam::tools

#endif  // FULLSLAM_TOOLS_COMMANDS_H_
