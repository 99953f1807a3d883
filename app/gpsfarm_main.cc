// gpsfarm: one binary, one subcommand per task. The subcommands are registered by
// gps::app::AddAllCommands (gps/app/commands.h); each one's work lives in its library, so the
// libraries stay testable without a process.
//
// Exit status (gps/app/exit_codes.h; a library's Status maps to one by gps/app/exit_status.h):
// 0 success, 2 bad usage or invalid input (one line on stderr, nothing on stdout), 3 a numerical
// failure during training; the farm commands add theirs.

#include <CLI/CLI.hpp>

#include <iostream>
#include <stdexcept>
#include <string>

#include "gps/app/args.h"
#include "gps/app/commands.h"
#include "gps/app/exit_codes.h"
#include "gps/base/version.h"

int main(int argc, char** argv) {
  CLI::App app{"gpsfarm: MD-GPS with demonstrations for quadcopter control, run as sweeps"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("gpsfarm ") + gps::SoftwareVersion());
  int exit_code = gps::kExitOk;
  gps::app::AddAllCommands(app, &exit_code);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::cerr << "gpsfarm: " << e.what() << "\n";
    return gps::kExitUsage;
  } catch (const gps::app::UsageError& e) {
    std::cerr << "gpsfarm: " << e.what() << "\n";
    return gps::kExitUsage;
  } catch (const std::invalid_argument& e) {
    std::cerr << "gpsfarm: " << e.what() << "\n";
    return gps::kExitUsage;
  }
  return exit_code;
}
