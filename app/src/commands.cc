#include "gps/app/commands.h"

namespace gps::app {

void AddAllCommands(CLI::App& app, int* exit_code) {
  AddFlyCommand(app, exit_code);
  AddSweepCommand(app, exit_code);
  AddTrainCommand(app, exit_code);
  AddReportCommand(app, exit_code);
  AddCoordinatorCommand(app, exit_code);
  AddWorkerCommand(app, exit_code);
  AddClientCommands(app, exit_code);
  AddKeysCommand(app, exit_code);
  AddRunCommand(app, exit_code);
  AddDashboardCommand(app, exit_code);
}

}  // namespace gps::app
