#include "fullslam/commands.h"

#include <cstring>

namespace fullslam::tools {

namespace {

using AddCommand = void (*)(CLI::App*, std::function<int()>*);
struct NamedCommand {
  const char* name;
  AddCommand add;
};
// In the order --help lists them.
constexpr NamedCommand kCommands[] = {
    {"optimize", AddOptimizeCommand},
    {"simulate", AddSimulateCommand},
    {"import", AddImportCommand},
    {"extract", AddExtractCommand},
    {"ekf", AddEkfCommand},
    {"run", AddRunCommand},
    {"consistency", AddConsistencyCommand},
    {"campaign", AddCampaignCommand},
    {"corrupt", AddCorruptCommand},
    {"eval", AddEvalCommand},
    {"plot", AddPlotCommand},
};

}  // namespace

void AddAllCommands(CLI::App* app, std::function<int()>* run) {
  for (const NamedCommand& c : kCommands) c.add(app, run);
}

void AddCommandsFor(CLI::App* app, std::function<int()>* run, int argc, char** argv) {
  if (argc > 1) {
    for (const NamedCommand& c : kCommands) {
      if (std::strcmp(argv[1], c.name) == 0) {
        c.add(app, run);
        return;
      }
    }
  }
  AddAllCommands(app, run);
}

}  // namespace fullslam::tools
