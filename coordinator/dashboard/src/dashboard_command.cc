// `gpsfarm dashboard --db PATH [--http ADDR]`: the dashboard of a store, until Ctrl-C.

#include <atomic>
#include <chrono>
#include <csignal>
#include <ostream>
#include <thread>

#include "gps/dashboard/dashboard.h"

namespace gps::dashboard {
namespace {

std::atomic<int> g_stop_signal{0};
extern "C" void GpsDashboardOnStopSignal(int signal) { g_stop_signal.store(signal); }

}  // namespace

Status RunDashboard(const DashboardOptions& options, std::ostream& out, std::ostream& err) {
  std::unique_ptr<Dashboard> dashboard;
  if (const Status s = Dashboard::Start(options, &dashboard); !s.ok()) {
    err << "gpsfarm dashboard: " << s.message() << "\n";
    return s;
  }
  g_stop_signal.store(0);
  std::signal(SIGINT, GpsDashboardOnStopSignal);
  std::signal(SIGTERM, GpsDashboardOnStopSignal);
  // The URL on stdout, alone on its line, so that scripts (and tests) can read it.
  out << dashboard->url() << std::endl;
  err << "gpsfarm dashboard: serving " << options.db_path << " read-only at " << dashboard->url()
      << " (Ctrl-C stops)\n";
  while (g_stop_signal.load() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(100));
  dashboard->Stop();
  return Status::Ok();
}

}  // namespace gps::dashboard
