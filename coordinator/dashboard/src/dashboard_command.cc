// `gpsfarm dashboard --db PATH [--http ADDR]`: the dashboard of a store, until Ctrl-C.

#include <CLI/CLI.hpp>

#include <atomic>
#include <chrono>
#include <csignal>
#include <iostream>
#include <thread>

#include "gps/base/exit_codes.h"
#include "gps/dashboard/dashboard.h"

namespace gps::dashboard {
namespace {

std::atomic<int> g_stop_signal{0};
extern "C" void GpsDashboardOnStopSignal(int signal) { g_stop_signal.store(signal); }

int RunDashboardCommand(const DashboardOptions& options) {
  std::unique_ptr<Dashboard> dashboard;
  if (const Status s = Dashboard::Start(options, &dashboard); !s.ok()) {
    std::cerr << "gpsfarm dashboard: " << s.message() << "\n";
    return kExitUsage;
  }
  g_stop_signal.store(0);
  std::signal(SIGINT, GpsDashboardOnStopSignal);
  std::signal(SIGTERM, GpsDashboardOnStopSignal);
  // The URL on stdout, alone on its line, so that scripts (and tests) can read it.
  std::cout << dashboard->url() << std::endl;
  std::cerr << "gpsfarm dashboard: serving " << options.db_path << " read-only at "
            << dashboard->url() << " (Ctrl-C stops)\n";
  while (g_stop_signal.load() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  dashboard->Stop();
  return kExitOk;
}

}  // namespace

void AddDashboardCommand(CLI::App& app, int* exit_code) {
  static DashboardOptions options;
  CLI::App* command = app.add_subcommand(
      "dashboard", "Serve a read-only web dashboard of a store (live while a farm writes it)");
  command->add_option("--db", options.db_path, "Results store (SQLite file, opened read-only)")
      ->required();
  command
      ->add_option("--http", options.http,
                   "Address to serve, HOST:PORT; port 0 picks a free one. Not loopback: needs "
                   "--token-file or --insecure")
      ->capture_default_str();
  command->add_option("--token-file", options.token_file,
                      "File (mode 0600) with the token every request must carry");
  command->add_flag("--insecure", options.insecure,
                    "Allow a non-loopback address without a token (warns)");
  command->callback([exit_code] { *exit_code = RunDashboardCommand(options); });
}

}  // namespace gps::dashboard
