// The command line of `gpsfarm coordinator` (gps::server::RunCoordinator), and its `--http`: the
// web dashboard, connected to the coordinator's live state here, so that the coordinator knows
// nothing of the dashboard (gps/server/live_state.h).

#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>

#include <cstdio>
#include <fstream>
#include <memory>
#include <string>
#include <utility>

#include "gps/app/args.h"
#include "gps/app/commands.h"
#include "gps/app/exit_status.h"
#include "gps/base/log.h"
#include "gps/config/sweep.h"
#include "gps/dashboard/dashboard.h"
#include "gps/live/live_farm.h"
#include "gps/server/coordinator.h"
#include "gps/server/live_state.h"

namespace gps::app {
namespace {

struct HttpOptions {
  /// Serve the web dashboard on this HOST:PORT, with the connected workers and leases from the
  /// coordinator's memory; empty: no dashboard. The token rule of the dashboard applies
  /// (non-loopback needs `token_file` or `insecure`).
  std::string address;
  std::string token_file;
  bool insecure = false;
  /// Written (atomically) with the dashboard's URL once it serves (`gpsfarm run` reads it).
  std::string url_file;
};

// The coordinator's dashboard: started once the coordinator listens (its store exists, the first
// snapshot is published), on threads of its own with its own read-only store connection, and
// handed every snapshot the coordinator publishes (a pointer swap: the loop never waits for it).
// Its log lines are the coordinator's.
class DashboardSink final : public server::LiveStateSink {
 public:
  DashboardSink(std::string db_path, HttpOptions http)
      : db_path_(std::move(db_path)), http_(std::move(http)) {}

  Status Open() override {
    dashboard::DashboardOptions options;
    options.db_path = db_path_;
    options.http = http_.address;
    options.token_file = http_.token_file;
    options.insecure = http_.insecure;
    options.live = live_;
    if (const Status s = dashboard::Dashboard::Start(options, &dashboard_); !s.ok()) {
      return Status::Error(s.code(), "dashboard: " + s.message());
    }
    ProcessLogger("coord")->info("dashboard at {}", dashboard_->url());
    if (!http_.url_file.empty()) {
      const std::string tmp = http_.url_file + ".tmp";
      {
        std::ofstream f(tmp, std::ios::trunc);
        f << dashboard_->url() << '\n';
      }
      std::rename(tmp.c_str(), http_.url_file.c_str());
    }
    return Status::Ok();
  }

  void Publish(live::FarmSnapshot snapshot) override { live_->Publish(std::move(snapshot)); }

  // Stopped and closed (its read connection too) before the coordinator closes the store.
  void Close() override {
    dashboard_->Stop();
    dashboard_.reset();
  }

 private:
  std::string db_path_;
  HttpOptions http_;
  std::shared_ptr<live::LiveFarm> live_ = std::make_shared<live::LiveFarm>();
  std::unique_ptr<dashboard::Dashboard> dashboard_;
};

}  // namespace

void AddCoordinatorCommand(CLI::App& app, int* exit_code) {
  static server::CoordinatorOptions options;
  static HttpOptions http;
  CLI::App* command =
      app.add_subcommand("coordinator", "Run the farm's coordinator (the store's only writer)");
  command->add_option("--db", options.db_path, "Results store (SQLite file, created if new)")
      ->required();
  command
      ->add_option("--bind", options.bind,
                   "ZeroMQ endpoint to bind; tcp://127.0.0.1:* picks a port")
      ->capture_default_str();
  command->add_option("--curve-secret", options.curve_secret_file,
                      "CURVE secret key file of the coordinator (gpsfarm keys); needs --allow");
  command->add_option("--allow", options.allow_path,
                      "Admitted public keys: a directory of *.pub files or a file with one key "
                      "per line");
  command->add_flag("--insecure", options.insecure,
                    "Allow a non-loopback bind without CURVE authentication (warns)");
  command->add_option("--lease-ms", options.lease_ms, "Job lease without progress [ms]")
      ->capture_default_str();
  command->add_option("--heartbeat-ms", options.heartbeat_ms, "Worker heartbeat period [ms]")
      ->capture_default_str();
  command->add_option("--max-attempts", options.max_attempts, "Default attempt budget per job")
      ->capture_default_str();
  command->add_option("--endpoint-file", options.endpoint_file,
                      "Write the bound endpoint to this file once listening");
  command->add_option("--http", http.address,
                      "Serve the web dashboard, with live workers and leases, on HOST:PORT "
                      "(port 0: a free one; not loopback: needs --http-token-file or "
                      "--http-insecure)");
  command->add_option("--http-token-file", http.token_file,
                      "File (mode 0600) with the token every dashboard request must carry");
  command->add_flag("--http-insecure", http.insecure,
                    "Allow a non-loopback --http without a token (warns)");
  command->add_option("--http-url-file", http.url_file,
                      "Write the dashboard's URL to this file once it serves");
  AddSweepLimitOptions(command, &options.sweep_limits);
  CLI::App* limits = command->get_option_group("Limits");
  limits
      ->add_option("--max-message-bytes", options.max_message_bytes,
                   "Largest message a peer may send; a larger one disconnects it [bytes]")
      ->capture_default_str();
  limits
      ->add_option("--max-pending-batches", options.max_pending_batches,
                   "Result batches of one worker waiting for the group commit")
      ->capture_default_str();
  limits
      ->add_option("--group-commit-ms", options.group_commit_ms,
                   "Longest a received result waits for more before the commit that stores "
                   "them together (0: commit at once) [ms]")
      ->capture_default_str();
  command->callback([exit_code] {
    // A failure to start is in the coordinator's log already.
    if (http.address.empty()) {
      *exit_code = ExitStatus(server::RunCoordinator(options));
      return;
    }
    DashboardSink dashboard(options.db_path, http);
    *exit_code = ExitStatus(server::RunCoordinator(options, &dashboard));
  });
}

}  // namespace gps::app
