#include "fullslam/commands.h"

namespace fullslam::tools {

void AddAllCommands(CLI::App* app, std::function<int()>* run) {
  AddOptimizeCommand(app, run);
  AddSimulateCommand(app, run);
  AddImportCommand(app, run);
  AddExtractCommand(app, run);
  AddEkfCommand(app, run);
  AddRunCommand(app, run);
  AddConsistencyCommand(app, run);
  AddCampaignCommand(app, run);
  AddCorruptCommand(app, run);
  AddEvalCommand(app, run);
  AddPlotCommand(app, run);
}

}  // namespace fullslam::tools
