#pragma once

// The live web dashboard of a results store (docs/dashboard.md): one page with
// client-side navigation (sweeps, a sweep's completion matrix and figure groups, a job's iterations
// and attempts, workers) and the JSON/SVG/CSV API under /api/ that the page itself uses. Served by
// `gpsfarm dashboard --db PATH`, by `gpsfarm run … --dashboard` and by `gpsfarm coordinator …
// --http ADDR` (which adds the live workers and leases, gps/live/live_farm.h).
//
// Read-only by construction: the store is opened with SQLITE_OPEN_READONLY and `query_only`
// (a WAL reader that never blocks the coordinator's writes), and the server answers GET and HEAD
// only. The figures and their numbers are the report's (gps/report/aggregate.h, figures.h).
//
// Threads: the HTTP server (libmicrohttpd) runs on two threads of its own that poll every
// connection with epoll, so a slow client holds a connection slot, never a thread. Requests that
// read the store are served one at a time (one read connection, its caches and one core at most),
// so a dashboard cannot take more than one core from a coordinator it shares a machine with; the
// page and its assets are served from memory beside them. Every request is checked before it
// reaches the model, and nothing a request does can end the process (docs/dashboard.md
// "Security").

#include <iosfwd>
#include <memory>
#include <string>

#include "gps/base/status.h"
#include "gps/live/live_farm.h"

namespace gps::dashboard {

// The coordinator's live state, under the names the dashboard has always used for it.
using live::FarmSnapshot;
using live::LiveFarm;
using live::LiveLease;
using live::LiveWorker;

/// Where the HTTP server listens: "HOST:PORT" with HOST an IPv4 address, `localhost` or a
/// bracketed IPv6 address ("[::1]:8080"); port 0 picks a free port.
struct HttpAddress {
  std::string host;  ///< as given, without brackets
  int port = 0;
  /// 127.0.0.0/8, ::1 or localhost: reachable from this machine only.
  bool loopback() const;
  /// "host:port", IPv6 in brackets.
  std::string ToString() const;
};

/// Parses `text` as above; kInvalidArgument with a message naming the problem otherwise.
Status ParseHttpAddress(const std::string& text, HttpAddress* out);

struct DashboardOptions {
  std::string db_path;
  std::string http = "127.0.0.1:8080";
  /// A file holding the access token (>= 16 characters, mode 0600): every request must carry it
  /// (`Authorization: Bearer TOKEN`, or the cookie the page sets after `/?token=TOKEN`); a missing
  /// or wrong one gets 401. Required for a non-loopback address unless `insecure`.
  std::string token_file;
  /// Serve a non-loopback address without a token (warns): anyone who reaches the port reads
  /// the store.
  bool insecure = false;
  /// How often the page asks whether anything changed [ms].
  int poll_ms = 1000;
  /// The coordinator's live state, when the dashboard runs inside one; null otherwise.
  std::shared_ptr<const LiveFarm> live;
};

/// A running dashboard: started by Start, stopped (threads joined) by Stop or the destructor.
class Dashboard {
 public:
  /// Validates the options (address, token rule), opens the store read-only, binds and starts
  /// serving. kInvalidArgument for bad options or a refused address, the store's error otherwise.
  static Status Start(const DashboardOptions& options, std::unique_ptr<Dashboard>* out);

  ~Dashboard();
  Dashboard(const Dashboard&) = delete;
  Dashboard& operator=(const Dashboard&) = delete;

  /// "http://HOST:PORT/" with the bound port.
  const std::string& url() const;
  /// Stops accepting, finishes the requests in flight and joins the threads. Idempotent.
  void Stop();

  struct Impl;

 private:
  explicit Dashboard(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// `gpsfarm dashboard` (src/dashboard_command.cc; its command line is app/'s): starts a dashboard,
/// prints its URL alone on a line of `out` and one line on `err`, and serves until SIGINT or
/// SIGTERM (then ok). Start's error (also written to `err` as "gpsfarm dashboard: <why>") if it
/// cannot start.
Status RunDashboard(const DashboardOptions& options, std::ostream& out, std::ostream& err);

}  // namespace gps::dashboard
