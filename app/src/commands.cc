#include "gps/app/commands.h"

#include "gps/client/client.h"
#include "gps/dashboard/dashboard.h"
#include "gps/embedded/run.h"
#include "gps/farm/curve.h"
#include "gps/farm_worker/worker.h"
#include "gps/server/coordinator.h"

namespace gps::app {

void AddAllCommands(CLI::App& app, int* exit_code) {
  AddFlyCommand(app, exit_code);
  AddSweepCommand(app, exit_code);
  AddTrainCommand(app, exit_code);
  AddReportCommand(app, exit_code);
  server::AddCoordinatorCommand(app, exit_code);
  farm_worker::AddWorkerCommand(app, exit_code);
  client::AddClientCommands(app, exit_code);
  farm::AddKeysCommand(app, exit_code);
  embedded::AddRunCommand(app, exit_code);
  dashboard::AddDashboardCommand(app, exit_code);
}

}  // namespace gps::app
